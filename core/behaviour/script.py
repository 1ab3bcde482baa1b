"""BehaviorTree.CPP v4 scripts, the subset voxcegar checks: parse once, run on a blackboard.

The subset (anything else is a :class:`BehaviourError` at parse time, naming file:line and the code):

- literals ``true`` / ``false``, integers (decimal or ``0x`` hex), ``'strings'`` (enum values, target names);
- names (blackboard entries; ``@x`` is the root blackboard's ``x``; the front end's renamed entries such as
  ``Pick.goal`` carry dots);
- ``:=`` (create or overwrite), ``=`` (the entry must exist), ``+=`` ``-=`` (ints);
- ``== != < <= > >=`` (chainable, as in BehaviorTree.CPP), ``&& || !``, ``+ - *`` and unary ``-`` on ints,
  ``( )``, ``c ? a : b``; statements separated by ``;``.

Precedence and evaluation order follow BehaviorTree.CPP v4's Pratt parser (``src/script_parser.cpp``) and
``operators.hpp``: ``&&`` / ``||`` evaluate both operands (no short circuit); a comparison chain stops at the
first false link; ``?:`` evaluates only the chosen branch; an assignment's value is the value it stored.

Where BehaviorTree.CPP converts silently (every number is a double there, ``true == 1``, a string compared with
a number is parsed as one) this subset is typed instead: ``bool``, ``int`` and ``str`` never mix, and a mix is a
type error when the script runs, so the checker refuses a script rather than guess. Ints stay within
-32768..32767 (the model's variable range); leaving it is an error too.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Union

from .tree import BehaviourError

if TYPE_CHECKING:
    from .board import Board

Value = bool | int | str
#: what a script runs on: a blackboard of values, or the compiler's board of assumed values
Env = Union[dict[str, Value], "Board"]

INT_MIN, INT_MAX = -32768, 32767

# token kinds: one regex alternative each; order matters (two-char operators before one-char ones)
_TOKEN = re.compile(r"""
    (?P<ws>\s+)
  | (?P<str>'[^']*')
  | (?P<badstr>'[^']*$)
  | (?P<real>\d+\.\d+(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)
  | (?P<hex>0[xX][0-9a-fA-F]+)
  | (?P<int>\d+)
  | (?P<name>@?[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)
  | (?P<op>:=|\+=|-=|\*=|/=|==|!=|<=|>=|&&|\|\||\.\.|[-+*/<>=!?:();&|^~])
""", re.VERBOSE)

_ASSIGN = (":=", "=", "+=", "-=")
_COMPARE = ("==", "!=", "<", "<=", ">", ">=")
# left binding powers, as BehaviorTree.CPP's script_parser.cpp
_BP = {":=": 2, "=": 2, "+=": 2, "-=": 2, "?": 4, "||": 6, "&&": 8,
       "==": 10, "!=": 10, "<": 10, "<=": 10, ">": 10, ">=": 10, "+": 16, "-": 16, "*": 18}
_COMPARISON_BP, _TERNARY_BP, _PREFIX_BP = 10, 4, 20
# BehaviorTree.CPP operators this subset leaves out, and why one would miss them
_UNSUPPORTED = {"/": "division", "*=": "'*='", "/=": "'/='", "..": "string concatenation '..'",
                "&": "bitwise '&'", "|": "bitwise '|'", "^": "bitwise '^'", "~": "bitwise '~'"}


@dataclass(frozen=True)
class _Tok:
    kind: str   # "lit", "name", "op", "end"
    text: str   # as written (a string literal without its quotes)
    pos: int    # 0-based offset in the code
    value: Value | None = None


# AST nodes are tuples: ("lit", v) ("name", n) ("neg", e) ("not", e) ("bin", op, l, r)
# ("cmp", ops, operands) ("if", c, t, e) ("assign", op, name, rhs)
_Node = tuple


def _type_name(v: Value) -> str:
    return "bool" if isinstance(v, bool) else "int" if isinstance(v, int) else "string"


def _same_type(a: Value, b: Value) -> bool:
    return type(a) is type(b)


@dataclass(frozen=True)
class Script:
    """A parsed script.

    code   : the text as written (after the front end's renaming)
    file, line : where it is written (the XML element carrying it)
    reads  : entries whose value or existence the script depends on (``=`` needs its entry to exist, ``+=``
             reads it); writes: entries it may assign
    """

    code: str
    file: str
    line: int
    reads: frozenset[str]
    writes: frozenset[str]
    _stmts: tuple[_Node, ...] = field(repr=False, compare=False, default=())
    _names: tuple[tuple[int, int, str], ...] = field(repr=False, compare=False, default=())

    def _fail(self, message: str) -> BehaviourError:
        return BehaviourError(self.file, self.line, f"script {self.code!r}: {message}")

    def run(self, bb: Env) -> tuple[Value | None, Env]:
        """Execute the statements in order on a copy of ``bb`` (a dict, or the compiler's :class:`.board.Board`).

        Returns (the value of the last statement, None for empty code; the new blackboard, a new copy).
        BehaviourError (file:line and the code) on reading an unset entry, ``=`` to an unset entry, a type
        error or an int leaving -32768..32767."""
        env = bb.copy()
        value: Value | None = None
        for s in self._stmts:
            value = self._eval(s, env)
        return value, env

    def renamed(self, names: Mapping[str, str]) -> Script:
        """The same script with blackboard names replaced (``names``: as written -> new), e.g. SubTree expansion.

        Names absent from ``names`` are kept."""
        out, last = [], 0
        for start, end, n in self._names:
            out.append(self.code[last:start])
            out.append(names.get(n, n))
            last = end
        out.append(self.code[last:])
        return parse_script("".join(out), self.file, self.line)

    # -- evaluation ---------------------------------------------------------------------------------------

    def _int(self, v: Value, what: str) -> int:
        if not isinstance(v, int) or isinstance(v, bool):
            raise self._fail(f"{what} needs an int, got {_type_name(v)} {v!r}")
        return v

    def _bool(self, v: Value, what: str) -> bool:
        if not isinstance(v, bool):
            raise self._fail(f"{what} needs a bool, got {_type_name(v)} {v!r}")
        return v

    def _ranged(self, v: int, what: str) -> int:
        if not INT_MIN <= v <= INT_MAX:
            raise self._fail(f"{what} gives {v}, outside {INT_MIN}..{INT_MAX}")
        return v

    def _eval(self, n: _Node, env: Env) -> Value:
        kind = n[0]
        if kind == "lit":
            return n[1]
        if kind == "name":
            if n[1] not in env:
                raise self._fail(f"reads the unset entry {n[1]!r}")
            return env[n[1]]
        if kind == "neg":
            return self._ranged(-self._int(self._eval(n[1], env), "'-'"), "'-'")
        if kind == "not":
            return not self._bool(self._eval(n[1], env), "'!'")
        if kind == "bin":
            op = n[1]
            lv, rv = self._eval(n[2], env), self._eval(n[3], env)  # both, in order, as BehaviorTree.CPP
            if op in ("&&", "||"):
                lb, rb = self._bool(lv, f"{op!r}"), self._bool(rv, f"{op!r}")
                return (lb and rb) if op == "&&" else (lb or rb)
            li, ri = self._int(lv, f"{op!r}"), self._int(rv, f"{op!r}")
            return self._ranged(li + ri if op == "+" else li - ri if op == "-" else li * ri, f"{op!r}")
        if kind == "cmp":
            ops, operands = n[1], n[2]
            lv = self._eval(operands[0], env)
            for op, e in zip(ops, operands[1:], strict=True):
                rv = self._eval(e, env)
                if not _same_type(lv, rv):
                    raise self._fail(f"{op!r} compares {_type_name(lv)} {lv!r} with {_type_name(rv)} {rv!r}")
                if op not in ("==", "!=") and not (isinstance(lv, int) and not isinstance(lv, bool)):
                    raise self._fail(f"{op!r} needs ints, got {_type_name(lv)} {lv!r}")
                ok = {"==": lv == rv, "!=": lv != rv}.get(op)
                if ok is None:
                    a, b = int(lv), int(rv)
                    ok = {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[op]
                if not ok:
                    return False  # BehaviorTree.CPP stops the chain here
                lv = rv
            return True
        if kind == "if":
            c = self._bool(self._eval(n[1], env), "'?:'")
            return self._eval(n[2] if c else n[3], env)
        if kind == "assign":
            op, name, rhs = n[1], n[2], n[3]
            if op != ":=" and name not in env:
                raise self._fail(f"{op!r} to the unset entry {name!r} (':=' creates an entry)")
            v = self._eval(rhs, env)
            if op in ("+=", "-="):
                old = self._int(env[name], f"{op!r} on {name!r}")
                d = self._int(v, f"{op!r}")
                v = self._ranged(old + d if op == "+=" else old - d, f"{op!r} on {name!r}")
            elif name in env and not _same_type(env[name], v):
                raise self._fail(f"{op!r} stores {_type_name(v)} {v!r} in {name!r}, which holds "
                                 f"{_type_name(env[name])} {env[name]!r}")
            env[name] = v
            return v
        raise AssertionError(kind)  # the parser makes no other node


class _Parser:
    """A Pratt parser over the tokens, with BehaviorTree.CPP's binding powers."""

    def __init__(self, code: str, file: str, line: int) -> None:
        self.code, self.file, self.line = code, file, line
        self.toks = self._tokenize()
        self.i = 0
        self.reads: set[str] = set()
        self.writes: set[str] = set()

    def fail(self, pos: int, message: str) -> BehaviourError:
        return BehaviourError(self.file, self.line, f"script {self.code!r}: {message} at column {pos + 1}")

    def _tokenize(self) -> list[_Tok]:
        out: list[_Tok] = []
        pos = 0
        while pos < len(self.code):
            m = _TOKEN.match(self.code, pos)
            if m is None:
                raise self.fail(pos, f"unexpected character {self.code[pos]!r}")
            kind, text = m.lastgroup, m.group()
            if kind == "badstr":
                raise self.fail(pos, "unterminated string")
            if kind == "real":
                raise self.fail(pos, f"real number {text} is outside the subset (ints only)")
            if kind in ("int", "hex"):
                v = int(text, 16 if kind == "hex" else 10)
                if v > INT_MAX + 1:  # -32768 is '-' applied to 32768
                    raise self.fail(pos, f"integer {text} is outside {INT_MIN}..{INT_MAX}")
                out.append(_Tok("lit", text, pos, v))
            elif kind == "str":
                out.append(_Tok("lit", text[1:-1], pos, text[1:-1]))
            elif kind == "name":
                if text in ("true", "false"):
                    out.append(_Tok("lit", text, pos, text == "true"))
                else:
                    out.append(_Tok("name", text, pos))
            elif kind == "op":
                if text in _UNSUPPORTED:
                    raise self.fail(pos, f"{_UNSUPPORTED[text]} is outside the subset")
                out.append(_Tok("op", text, pos))
            pos = m.end()
        out.append(_Tok("end", "", len(self.code)))
        return out

    def peek(self) -> _Tok:
        return self.toks[self.i]

    def advance(self) -> _Tok:
        t = self.toks[self.i]
        if t.kind != "end":
            self.i += 1
        return t

    def is_op(self, *ops: str) -> bool:
        t = self.peek()
        return t.kind == "op" and t.text in ops

    def statements(self) -> list[_Node]:
        out: list[_Node] = []
        while self.is_op(";"):
            self.advance()
        while self.peek().kind != "end":
            out.append(self.expr(0))
            if self.peek().kind != "end" and not self.is_op(";"):
                t = self.peek()
                raise self.fail(t.pos, f"expected ';' or the end, got {t.text!r}")
            while self.is_op(";"):
                self.advance()
        return out

    def prefix(self) -> _Node:
        t = self.advance()
        if t.kind == "lit":
            v = t.value
            if isinstance(v, int) and not isinstance(v, bool) and v > INT_MAX:
                raise self.fail(t.pos, f"integer {t.text} is outside {INT_MIN}..{INT_MAX}")
            return ("lit", v)
        if t.kind == "name":
            return ("name", t.text)
        if t.kind == "op" and t.text == "-":
            nxt = self.peek()
            if nxt.kind == "lit" and isinstance(nxt.value, int) and not isinstance(nxt.value, bool):
                # a negative literal, so that -32768 is written as BehaviorTree.CPP users write it
                self.advance()
                return self._postfix_literal(-int(nxt.value), nxt)
            return ("neg", self.expr(_PREFIX_BP))
        if t.kind == "op" and t.text == "!":
            return ("not", self.expr(_PREFIX_BP))
        if t.kind == "op" and t.text == "(":
            e = self.expr(0)
            if not self.is_op(")"):
                raise self.fail(self.peek().pos, f"expected ')', got {self.peek().text or 'the end'!r}")
            self.advance()
            return e
        raise self.fail(t.pos, f"expected an operand, got {t.text or 'the end'!r}")

    def _postfix_literal(self, v: int, t: _Tok) -> _Node:
        if not INT_MIN <= v <= INT_MAX:
            raise self.fail(t.pos, f"integer -{t.text} is outside {INT_MIN}..{INT_MAX}")
        return ("lit", v)

    def expr(self, min_bp: int) -> _Node:
        left = self.prefix()
        while True:
            t = self.peek()
            lbp = _BP.get(t.text, -1) if t.kind == "op" else -1
            if lbp < 0 or lbp < min_bp:
                return left
            if t.text in _ASSIGN:
                if left[0] != "name":
                    raise self.fail(t.pos, f"the left of {t.text!r} is not a blackboard entry")
                self.advance()
                rhs = self.expr(0)
                if t.text != ":=":
                    self.reads.add(left[1])
                self.writes.add(left[1])
                return ("assign", t.text, left[1], rhs)
            if t.text == "?":
                self.advance()
                then = self.expr(0)
                if not self.is_op(":"):
                    raise self.fail(self.peek().pos, f"expected ':' in '?:', got {self.peek().text or 'the end'!r}")
                self.advance()
                return ("if", left, then, self.expr(_TERNARY_BP))
            if t.text in _COMPARE:
                ops, operands = [], [left]
                while self.is_op(*_COMPARE):
                    ops.append(self.advance().text)
                    operands.append(self.expr(_COMPARISON_BP + 1))
                left = ("cmp", tuple(ops), tuple(operands))
                continue
            self.advance()
            left = ("bin", t.text, left, self.expr(lbp + 1))


def _collect_reads(n: _Node, out: set[str]) -> None:
    if n[0] == "name":
        out.add(n[1])
    elif n[0] == "assign":
        _collect_reads(n[3], out)
    elif n[0] in ("neg", "not"):
        _collect_reads(n[1], out)
    elif n[0] == "bin":
        _collect_reads(n[2], out)
        _collect_reads(n[3], out)
    elif n[0] == "cmp":
        for e in n[2]:
            _collect_reads(e, out)
    elif n[0] == "if":
        for e in n[1:]:
            _collect_reads(e, out)


def parse_script(code: str, file: str, line: int) -> Script:
    """Parse ``code`` (written at ``file``:``line``). BehaviourError (file:line, the code, the column) outside
    the subset or on a syntax error."""
    p = _Parser(code, file, line)
    stmts = p.statements()
    reads = set(p.reads)
    for s in stmts:
        _collect_reads(s, reads)
    names = tuple((t.pos, t.pos + len(t.text), t.text) for t in p.toks if t.kind == "name")
    return Script(code, file, line, frozenset(reads), frozenset(p.writes), tuple(stmts), names)
