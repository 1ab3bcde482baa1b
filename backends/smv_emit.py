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
"""

from __future__ import annotations

import builtins
import io
import re
import sys
from dataclasses import dataclass, field

from voxcegar.core.model import (kind_of, ARITH_OPS, And, Binary, BoolType, Case, Const,
                                 Expr, Ite, Lookup, Model, Neg, Not, Or, Var, Bounds, evaluate,
                                 lookup_runs)

from .smv_fit import LIMIT, fit_model

#: most terms in one ``&``/``|`` group, branches in one ``case``, runs in one lookup node
CHUNK = 64
LOOKUP_FANOUT = 16

BOOL, INT = "bool", "int"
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
    def __init__(self, model: Model) -> None:
        self.m = model
        self.helpers: list[tuple[str, str]] = []
        self.kinds: dict[str, str] = {}
        self.bounds_of = Bounds(model)
        self.memo: dict[int, tuple[Expr, str]] = {}  # id(expr) -> (expr kept alive, helper name)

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
        hit = self.memo.get(id(e))
        if hit is not None:
            return hit[1]
        parts = [self.as_(a, BOOL) for a in args]
        while len(parts) > CHUNK:
            parts = [self.helper("(" + sym.join(parts[i:i + CHUNK]) + ")") if len(parts[i:i + CHUNK]) > 1
                     else parts[i] for i in range(0, len(parts), CHUNK)]
        text = "(" + sym.join(parts) + ")"
        if len(args) > CHUNK:
            name = self.helper(text)
            self.memo[id(e)] = (e, name)
            return name
        return text

    def case(self, e: Case) -> str:
        want = self.kind(e)
        hit = self.memo.get(id(e))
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
        self.memo[id(e)] = (e, name)
        return name

    def lookup(self, e: Lookup) -> str:
        hit = self.memo.get(id(e))
        if hit is not None:
            return hit[1]
        idx = self.as_(e.index, INT)
        if not isinstance(e.index, Var):
            idx = self.helper(idx)
        # runs (last index, value) covering the index's interval in order
        runs = [(last, value) for _, last, value in lookup_runs(e, *self.bounds(e.index))]
        if not runs:  # cannot happen for a non-empty interval; keep the text total anyway
            return _int_lit(e.default)
        text = self.lookup_tree(idx, runs)
        if len(runs) > 1:
            text = self.helper(text)
        self.memo[id(e)] = (e, text)
        return text

    def lookup_tree(self, idx: str, runs: list[tuple[int, int]]) -> str:
        """A value that equals run i's value when ``idx`` lies in run i (runs sorted, contiguous)."""
        if len(runs) == 1:
            return _int_lit(runs[0][1])
        if len(runs) <= LOOKUP_FANOUT:
            body = "".join(f"{idx} <= {_int_lit(end)} : {_int_lit(v)}; " for end, v in runs[:-1])
            return f"(case {body}TRUE : {_int_lit(runs[-1][1])}; esac)"
        size = -(-len(runs) // LOOKUP_FANOUT)
        kids = [runs[i:i + size] for i in range(0, len(runs), size)]
        parts = []
        for k in kids:
            sub = self.lookup_tree(idx, k)
            parts.append((k[-1][0], sub if len(k) == 1 else self.helper(sub)))
        body = "".join(f"{idx} <= {_int_lit(end)} : {t}; " for end, t in parts[:-1])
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


def _assigns(em: _Emitter, model: Model) -> tuple[list[str], dict[str, tuple[str, int]], list[tuple[str, str]]]:
    """(the ASSIGN lines, range check -> (variable, option), range check DEFINEs) of ``model``'s state."""
    assigns: list[str] = []
    range_checks: dict[str, tuple[str, int]] = {}
    range_defs: list[tuple[str, str]] = []
    for v, t in model.state.items():
        want = BOOL if isinstance(t, BoolType) else INT
        vals = []
        for o in model.init[v]:
            x = evaluate(o, {}, model)
            vals.append(("TRUE" if bool(x) else "FALSE") if want == BOOL else _int_lit(int(x)))
        vals = list(dict.fromkeys(vals))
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
                    cond = f"({val} >= {_int_lit(rng[0])} & {val} <= {_int_lit(rng[1])})"
                    range_defs.append((ok, cond))
                    range_checks[ok] = (v, k)
                    text = f"(case {ok} : {val}; TRUE : {_int_lit(rng[0])}; esac)"
            opts.append(text)
        opts = list(dict.fromkeys(opts))
        rhs = opts[0] if len(opts) == 1 else "{" + ", ".join(opts) + "}"
        assigns.append(f"  next(v_{v}) := {rhs};\n")
    return assigns, range_checks, range_defs


def emit(model: Model) -> Emitted:
    """The SMV text of ``model`` (validated first, then fitted into NuSMV's 32-bit integers by
    :func:`~.smv_fit.fit_model`, which may raise ModelNotSupported) and its name maps."""
    model.validate()
    fitted = fit_model(model)
    model = fitted.model
    if sys.getrecursionlimit() < 20000:
        sys.setrecursionlimit(20000)  # deep expression trees (the emitter recurses on them)
    em = _Emitter(model)
    out = io.StringIO()
    w = out.write
    w("-- generated by voxcegar; identifiers are generated, no user text is included\n")
    w("MODULE main\n")
    state_map = {"v_" + n: n for n in model.state}
    input_map = {"i_" + n: n for n in model.inputs}
    w("VAR\n")
    for n, t in model.state.items():
        w(f"  v_{n} : {_type_text(t, state=True)};\n")
    for n, t in model.inputs.items():
        w(f"  i_{n} : {_type_text(t)};\n")

    defines: list[tuple[str, str]] = []
    for n in model.define_order():
        defines.append(("d_" + n, em.expr(model.defines[n])))

    assigns, range_checks, range_defs = _assigns(em, model)

    inv_defs: list[tuple[str, str]] = []
    inv_map: dict[str, str] = {}
    for n, e in model.invariants.items():
        inv_defs.append(("c_" + n, em.as_(e, BOOL)))
        inv_map["p_" + n] = n

    w("DEFINE\n")
    for name, text in defines + em.helpers + range_defs + inv_defs:
        w(f"  {name} := {text};\n")
    w("ASSIGN\n")
    for line in assigns:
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
