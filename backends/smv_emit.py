"""Emit a :class:`~voxcegar.core.model.Model` as SMV text (NuSMV 2.5 dialect, read by nuXmv too).

What the text looks like, and why:

* Only generated identifiers appear: state variables ``v_<name>``, inputs
  ``i_<name>``, defines ``d_<name>``, invariant bodies ``c_<name>``, range checks
  ``r_<k>``, helpers ``h_<k>``, properties ``p_<name>`` and ``q_all``. The prefixes
  keep IR names off SMV's reserved words; ``model.name`` and ``model.meta`` (user
  strings) are never written.
* Enum variables become integer ranges ``0..n-1`` (the IR evaluates enums as their
  position, and compares them with integer constants).
* Inputs are ``VAR`` s with no assignment: free in every step, paired with the
  state of the same step, and readable by ``INVARSPEC`` (an ``IVAR`` is not).
* Booleans are strictly typed: ``toint(b)`` where an integer is wanted, ``(e != 0)``
  where a boolean is wanted. Every compound expression is parenthesised, binary
  ``-`` has spaces around it, negative constants are written ``(- k)``, and every
  ``case`` ends with ``TRUE :``.
* NuSMV evaluates an assignment in *every* state, reachable or not, and stops on
  a value outside the variable's range. The IR only requires reachable successors
  to be in range. So an option whose interval bound leaves the range is guarded
  (``case`` in range : e; ``TRUE`` : lo) and its range check ``r_k`` joins the
  checked property ``q_all``: a reachable out-of-range successor then shows up as
  a counterexample that no IR invariant explains, which the backend reports as a
  model error. Unreachable states cannot change the answer.
* Size and depth: ``Lookup`` tables become a search tree over runs of equal
  values (each node a small ``case`` of ``idx <= end`` conditions, split into
  helper DEFINEs); long ``&``/``|`` chains become trees of helper DEFINEs of at
  most :data:`CHUNK` terms; a long ``case`` becomes a tree of groups (each with
  "one of my conditions holds" and "my value then"), not a chain, because NuSMV
  flattens defines recursively and a chain of 4 000 helpers overflows its stack
  just as a flat 60 000-term chain does. No expression gets near the sizes that
  hurt (a flat 5 000-branch case took 4.7 s, 20 000 took 124 s).
* Words: NuSMV encodes an integer range value by value, so a pose variable of 40 449 values took 55 s to
  build a two-option successor whose bit-vector (``unsigned word[N]``) twin took 0.01 s. A non-negative
  state variable with at least ``word_min`` values is a word when every init and next option of it can be
  one (constants, word variables, ``+``/``-``, ``case`` over such, lookups of non-negative tables: a
  "wordable" expression, all of one width N with one bit of headroom, so no operand or result the IR bounds
  admit can wrap). Where an integer is wanted a word is read through ``toint``. Word unions (``{a, b}``) are
  not NuSMV 2.5 SMV: a word variable with several options gets ``TRANS``/``INIT`` disjunctions instead.
"""

from __future__ import annotations

import builtins
import io
import re
import sys
from dataclasses import dataclass, field

from voxcegar.core.model import (kind_of, ARITH_OPS, COMPARE_OPS, And, Binary, BoolType, Case, Const,
                                 Expr, Ite, Lookup, Model, Neg, Not, Or, Var, Bounds, evaluate,
                                 lookup_runs)

from .smv_fit import LIMIT, Fitted, fit_model

#: the fewest values of a state variable written as a word (see the module doc)
WORD_MIN = 1024
#: most terms in one ``&``/``|`` group, branches in one ``case``, runs in one lookup node
CHUNK = 64
LOOKUP_FANOUT = 16

BOOL, INT, WORD = "bool", "int", "word"
_IDENT = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass
class Emitted:
    """The SMV text of a model and how its names map back."""

    text: str
    property: str                      # the property to check (all invariants + range checks)
    state: dict[str, str]              # SMV name -> IR state variable
    inputs: dict[str, str]             # SMV name -> IR input
    invariants: dict[str, str]         # SMV property name -> IR invariant
    range_checks: dict[str, tuple[str, int]] = field(default_factory=dict)  # r_k -> (IR var, option)
    helpers: int = 0
    model: Model | None = None      # the model written: ``fit_model`` of the input (often the same)
    offsets: dict[str, int] = field(default_factory=dict)  # IR name -> value written = value - offset

    @builtins.property  # the field above is called `property` (the SMV property's name)
    def names(self) -> dict[str, str]:
        """SMV variable name -> IR name, for every variable a trace prints."""
        return {**self.state, **self.inputs}


def _int_lit(v: int) -> str:
    return str(v) if v >= 0 else f"(- {-v})"


class _Emitter:
    def __init__(self, model: Model, word_min: int = WORD_MIN) -> None:
        self.m = model
        self.helpers: list[tuple[str, str]] = []
        self.kinds: dict[str, str] = {}
        self.bounds_of = Bounds(model)
        self.memo: dict[tuple[int, str], tuple[Expr, str]] = {}  # (id(expr), kind) -> (expr alive, helper name)
        self.words: set[str] = set()   # state variables written as unsigned word[width]
        self.width = 0
        self._wordable: dict[int, tuple[Expr, bool]] = {}
        self._choose_words(word_min)

    # ---------------------------------------------------------- words

    def _choose_words(self, word_min: int) -> None:
        """The largest set of candidates whose init and next options are all wordable given the set."""
        cand = {v for v, t in self.m.state.items()
                if not isinstance(t, BoolType) and t.span()[0] >= 0 and t.size() >= word_min}
        if not cand:
            return
        self.width = max(self.m.state[v].span()[1] for v in cand).bit_length() + 1
        while True:   # dropping a candidate can make another's options unwordable: until none drops
            self.words, self._wordable = cand, {}
            keep = {v for v in cand if all(self.wordable(o) for o in self.m.init[v] + self.m.next[v])}
            if keep == cand:
                break
            cand = keep
        if not cand:
            self.width = 0

    def wordable(self, e: Expr) -> bool:
        """Can ``e`` be written as a word of ``width`` bits without wrapping (by its IR bounds)?"""
        hit = self._wordable.get(id(e))
        if hit is not None:
            return hit[1]
        lo, hi = self.bounds(e)
        ok = lo >= 0 and hi < (1 << self.width) and self.kind(e) == INT
        if ok and not isinstance(e, Const):
            if isinstance(e, Var):
                ok = e.name in self.words
            elif isinstance(e, Binary):
                ok = e.op in ("+", "-") and self.wordable(e.left) and self.wordable(e.right)
            elif isinstance(e, Ite):
                ok = self.wordable(e.then) and self.wordable(e.other)
            elif isinstance(e, Case):
                ok = all(self.wordable(v) for _, v in e.branches) and self.wordable(e.default)
            else:
                ok = isinstance(e, Lookup)   # its values are constants within the bounds
        self._wordable[id(e)] = (e, ok)
        return ok

    def isword(self, e: Expr) -> bool:
        """Is ``e`` a word by nature (a word variable, or arithmetic on one), not only writable as one?"""
        if isinstance(e, Var):
            return e.name in self.words
        if isinstance(e, Binary) and e.op in ("+", "-"):
            return (self.isword(e.left) or self.isword(e.right)) and self.wordable(e)
        return False

    def lit(self, v: int, want: str) -> str:
        return f"0ud{self.width}_{v}" if want == WORD else _int_lit(v)

    def wexpr(self, e: Expr) -> str:
        """``e`` (wordable) as a word."""
        if isinstance(e, Const):
            return self.lit(int(e.value), WORD)
        if isinstance(e, Var):
            return self.ref(e.name)
        if isinstance(e, Binary):
            return f"({self.wexpr(e.left)} {e.op} {self.wexpr(e.right)})"
        if isinstance(e, Ite):
            return f"(case {self.as_(e.cond, BOOL)} : {self.wexpr(e.then)}; TRUE : {self.wexpr(e.other)}; esac)"
        if isinstance(e, Case):
            return self.case(e, WORD)
        if isinstance(e, Lookup):
            return self.lookup(e, WORD)
        raise TypeError(f"cannot emit {e!r} as a word")

    # ---------------------------------------------------------- naming

    def ref(self, name: str) -> str:
        if name in self.m.state:
            return "v_" + name
        if name in self.m.inputs:
            return "i_" + name
        if name in self.m.defines:
            return "d_" + name
        raise KeyError(name)

    def helper(self, text: str) -> str:
        name = f"h_{len(self.helpers)}"
        self.helpers.append((name, text))
        return name

    # ---------------------------------------------------------- types

    def kind(self, e: Expr) -> str:
        return kind_of(e, self.m, self.kinds)

    def bounds(self, e: Expr) -> tuple[int, int]:
        return self.bounds_of(e)

    # ---------------------------------------------------------- expressions

    def as_(self, e: Expr, want: str) -> str:
        if want == WORD:
            return self.wexpr(e)
        if self.isword(e):
            text = self.wexpr(e)
            return f"toint({text})" if want == INT else f"(toint({text}) != 0)"
        text = self.expr(e)
        have = self.kind(e)
        if have == want:
            return text
        if want == INT:
            return f"toint({text})"
        return f"({text} != 0)"

    def expr(self, e: Expr) -> str:
        if isinstance(e, Const):
            if isinstance(e.value, bool):
                return "TRUE" if e.value else "FALSE"
            return _int_lit(int(e.value))
        if isinstance(e, Var):
            return self.ref(e.name)
        if isinstance(e, Not):
            return f"(! {self.as_(e.arg, BOOL)})"
        if isinstance(e, Neg):
            return f"(- {self.as_(e.arg, INT)})"
        if isinstance(e, Binary):
            return self.binary(e)
        if isinstance(e, (And, Or)):
            return self.chain(e)
        if isinstance(e, Ite):
            want = self.kind(e)
            return (f"(case {self.as_(e.cond, BOOL)} : {self.as_(e.then, want)}; "
                    f"TRUE : {self.as_(e.other, want)}; esac)")
        if isinstance(e, Case):
            return self.case(e)
        if isinstance(e, Lookup):
            return self.lookup(e)
        raise TypeError(f"cannot emit {e!r}")

    def binary(self, e: Binary) -> str:
        op = e.op
        if (op in COMPARE_OPS and (self.isword(e.left) or self.isword(e.right))
                and self.wordable(e.left) and self.wordable(e.right)):
            return f"({self.wexpr(e.left)} {op} {self.wexpr(e.right)})"
        if op in ARITH_OPS or op in ("<", "<=", ">", ">="):
            return f"({self.as_(e.left, INT)} {op} {self.as_(e.right, INT)})"
        if op in ("=", "!="):
            both_bool = self.kind(e.left) == BOOL and self.kind(e.right) == BOOL
            want = BOOL if both_bool else INT
            return f"({self.as_(e.left, want)} {op} {self.as_(e.right, want)})"
        assert op in ("->", "<->")
        return f"({self.as_(e.left, BOOL)} {op} {self.as_(e.right, BOOL)})"

    def chain(self, e: And | Or) -> str:
        sym = " & " if isinstance(e, And) else " | "
        args = list(e.args)
        if len(args) == 1:
            return self.as_(args[0], BOOL)
        hit = self.memo.get((id(e), BOOL))
        if hit is not None:
            return hit[1]
        parts = [self.as_(a, BOOL) for a in args]
        while len(parts) > CHUNK:
            parts = [self.helper("(" + sym.join(parts[i:i + CHUNK]) + ")") if len(parts[i:i + CHUNK]) > 1
                     else parts[i] for i in range(0, len(parts), CHUNK)]
        text = "(" + sym.join(parts) + ")"
        if len(args) > CHUNK:
            name = self.helper(text)
            self.memo[(id(e), BOOL)] = (e, name)
            return name
        return text

    def case(self, e: Case, want: str | None = None) -> str:
        want = want or self.kind(e)
        hit = self.memo.get((id(e), want))
        if hit is not None:
            return hit[1]
        branches = [(self.as_(c, BOOL), self.as_(v, want)) for c, v in e.branches]
        default = self.as_(e.default, want)
        if len(branches) <= CHUNK:
            body = "".join(f"{c} : {v}; " for c, v in branches)
            return f"(case {body}TRUE : {default}; esac)"
        # A long first-match case as a tree of depth O(log n), not a chain (a chain of helper
        # defines is as deep for NuSMV's recursive flattener as one flat case): each node has
        # ``any`` (one of its conditions holds) and ``val`` (its value when ``any`` holds).
        nodes: list[tuple[str, str]] = []
        for i in range(0, len(branches), CHUNK):
            g = branches[i:i + CHUNK]
            anyc = self.helper("(" + " | ".join(c for c, _ in g) + ")") if len(g) > 1 else g[0][0]
            body = "".join(f"{c} : {v}; " for c, v in g[:-1])
            val = self.helper(f"(case {body}TRUE : {g[-1][1]}; esac)") if len(g) > 1 else g[0][1]
            nodes.append((anyc, val))
        while len(nodes) > LOOKUP_FANOUT:
            up = []
            for i in range(0, len(nodes), LOOKUP_FANOUT):
                g = nodes[i:i + LOOKUP_FANOUT]
                if len(g) == 1:
                    up.append(g[0])
                    continue
                anyc = self.helper("(" + " | ".join(a for a, _ in g) + ")")
                body = "".join(f"{a} : {v}; " for a, v in g[:-1])
                up.append((anyc, self.helper(f"(case {body}TRUE : {g[-1][1]}; esac)")))
            nodes = up
        body = "".join(f"{a} : {v}; " for a, v in nodes)
        name = self.helper(f"(case {body}TRUE : {default}; esac)")
        self.memo[(id(e), want)] = (e, name)
        return name

    def lookup(self, e: Lookup, want: str = INT) -> str:
        hit = self.memo.get((id(e), want))
        if hit is not None:
            return hit[1]
        ikind = WORD if self.isword(e.index) else INT
        idx = self.as_(e.index, ikind)
        if not isinstance(e.index, Var):
            idx = self.helper(idx)
        # runs (last index, value) covering the index's interval in order
        runs = [(last, value) for _, last, value in lookup_runs(e, *self.bounds(e.index))]
        if not runs:  # cannot happen for a non-empty interval; keep the text total anyway
            return self.lit(e.default, want)
        text = self.lookup_tree(idx, runs, ikind, want)
        if len(runs) > 1:
            text = self.helper(text)
        self.memo[(id(e), want)] = (e, text)
        return text

    def lookup_tree(self, idx: str, runs: list[tuple[int, int]], ikind: str = INT, want: str = INT) -> str:
        """A value that equals run i's value when ``idx`` lies in run i (runs sorted, contiguous); the index is
        an ``ikind`` and the values are written as ``want`` (integers or words)."""
        if len(runs) == 1:
            return self.lit(runs[0][1], want)
        if len(runs) <= LOOKUP_FANOUT:
            body = "".join(f"{idx} <= {self.lit(end, ikind)} : {self.lit(v, want)}; " for end, v in runs[:-1])
            return f"(case {body}TRUE : {self.lit(runs[-1][1], want)}; esac)"
        size = -(-len(runs) // LOOKUP_FANOUT)
        kids = [runs[i:i + size] for i in range(0, len(runs), size)]
        parts = []
        for k in kids:
            sub = self.lookup_tree(idx, k, ikind, want)
            parts.append((k[-1][0], sub if len(k) == 1 else self.helper(sub)))
        body = "".join(f"{idx} <= {self.lit(end, ikind)} : {t}; " for end, t in parts[:-1])
        return f"(case {body}TRUE : {parts[-1][1]}; esac)"


def _type_text(t: object, state: bool = False) -> str:
    """The SMV type. A state variable with a single value gets a second one (NuSMV stores a
    single-value variable as a constant and then refuses its assignments); its init and its
    guarded next only ever give the IR value, so the extra value is never reached."""
    if isinstance(t, BoolType):
        return "boolean"
    lo, hi = t.span()  # type: ignore[attr-defined]
    if state and lo == hi:
        lo, hi = (lo, hi + 1) if hi < LIMIT else (lo - 1, hi)
    return f"{lo}..{hi}"


def _assigns(em: _Emitter, model: Model
             ) -> tuple[list[str], list[str], dict[str, tuple[str, int]], list[tuple[str, str]]]:
    """(the ASSIGN lines, the INIT/TRANS sections of words with several options, range check -> (variable,
    option), range check DEFINEs) of ``model``'s state."""
    assigns: list[str] = []
    sections: list[str] = []
    range_checks: dict[str, tuple[str, int]] = {}
    range_defs: list[tuple[str, str]] = []
    for v, t in model.state.items():
        want = BOOL if isinstance(t, BoolType) else WORD if v in em.words else INT
        vals = []
        for o in model.init[v]:
            x = evaluate(o, {}, model)
            vals.append(("TRUE" if bool(x) else "FALSE") if want == BOOL else em.lit(int(x), want))
        vals = list(dict.fromkeys(vals))
        if want == WORD and len(vals) > 1:
            sections.append(f"INIT {' | '.join(f'(v_{v} = {x})' for x in vals)};\n")
        else:
            assigns.append(f"  init(v_{v}) := {vals[0] if len(vals) == 1 else '{' + ', '.join(vals) + '}'};\n")
        rng = None if isinstance(t, BoolType) else t.span()  # type: ignore[attr-defined]
        opts = []
        for k, o in enumerate(model.next[v]):
            text = em.as_(o, want)
            if rng is not None:
                blo, bhi = em.bounds(o)
                if blo < rng[0] or bhi > rng[1]:
                    val = text if _IDENT.match(text) else em.helper(text)
                    ok = f"r_{len(range_defs)}"
                    cond = f"({val} >= {em.lit(rng[0], want)} & {val} <= {em.lit(rng[1], want)})"
                    range_defs.append((ok, cond))
                    range_checks[ok] = (v, k)
                    text = f"(case {ok} : {val}; TRUE : {em.lit(rng[0], want)}; esac)"
            opts.append(text)
        opts = list(dict.fromkeys(opts))
        if want == WORD and len(opts) > 1:
            sections.append(f"TRANS {' | '.join(f'(next(v_{v}) = {x})' for x in opts)};\n")
            continue
        rhs = opts[0] if len(opts) == 1 else "{" + ", ".join(opts) + "}"
        assigns.append(f"  next(v_{v}) := {rhs};\n")
    return assigns, sections, range_checks, range_defs


#: the interpreter's recursion limit while emitting: the emitter recurses on expression trees (a pose's
#: successor chain can be thousands deep); the caller's own limit is restored afterwards
EMIT_RECURSION = 20000


def emit(model: Model, word_min: int = WORD_MIN) -> Emitted:
    """The SMV text of ``model`` (validated first, then fitted into NuSMV's 32-bit integers by
    :func:`~.smv_fit.fit_model`, which may raise ModelNotSupported) and its name maps."""
    model = model.validate().cone()   # observables (the voxel of an entry) cost NuSMV seconds to flatten
    fitted = fit_model(model)
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, EMIT_RECURSION))
    try:
        return _emit(fitted, word_min)
    finally:
        sys.setrecursionlimit(old)


def _emit(fitted: Fitted, word_min: int) -> Emitted:
    model = fitted.model
    em = _Emitter(model, word_min)
    out = io.StringIO()
    w = out.write
    w("-- generated by voxcegar; identifiers are generated, no user text is included\n")
    w("MODULE main\n")
    state_map = {"v_" + n: n for n in model.state}
    input_map = {"i_" + n: n for n in model.inputs}
    w("VAR\n")
    for n, t in model.state.items():
        w(f"  v_{n} : {f'unsigned word[{em.width}]' if n in em.words else _type_text(t, state=True)};\n")
    for n, t in model.inputs.items():
        w(f"  i_{n} : {_type_text(t)};\n")

    defines: list[tuple[str, str]] = []
    for n in model.define_order():
        e = model.defines[n]
        defines.append(("d_" + n, em.as_(e, em.kind(e))))   # a word read by an integer define: toint

    assigns, sections, range_checks, range_defs = _assigns(em, model)

    inv_defs: list[tuple[str, str]] = []
    inv_map: dict[str, str] = {}
    for n, e in model.invariants.items():
        inv_defs.append(("c_" + n, em.as_(e, BOOL)))
        inv_map["p_" + n] = n

    w("DEFINE\n")
    for name, text in defines + em.helpers + range_defs + inv_defs:
        w(f"  {name} := {text};\n")
    if assigns:
        w("ASSIGN\n")
    for line in assigns + sections:
        w(line)
    for n in model.invariants:
        w(f"INVARSPEC NAME p_{n} := c_{n};\n")
    if len(model.invariants) == 1 and not range_defs:
        prop = "p_" + next(iter(model.invariants))
    else:
        prop = "q_all"
        terms = [f"c_{n}" for n in model.invariants] + [name for name, _ in range_defs]
        while len(terms) > CHUNK:
            terms = [em.helper("(" + " & ".join(terms[i:i + CHUNK]) + ")")
                     for i in range(0, len(terms), CHUNK)]
            # late helpers: write them now (DEFINE sections may repeat)
            w("DEFINE\n")
            for name, text in em.helpers[-len(terms):]:
                w(f"  {name} := {text};\n")
        w(f"INVARSPEC NAME q_all := ({' & '.join(terms)});\n")
    return Emitted(text=out.getvalue(), property=prop, state=state_map, inputs=input_map,
                   invariants=inv_map, range_checks=range_checks, helpers=len(em.helpers), model=model,
                   offsets=fitted.offsets)
