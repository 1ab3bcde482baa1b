"""Fit a model into NuSMV's 32-bit integers, soundly, before it is emitted.

NuSMV 2.5.4 reads integer literals only up to 2**31 - 1 ("illegal integer" above) and
computes with C ``int``, so a value beyond that range anywhere in a model (a constant, a
table entry, a variable's range, or an intermediate sum) is either refused by the parser
or silently wraps. The IR has unbounded integers. :func:`fit_model` returns a model that
means the same thing and whose every value, at every node, lies within
``[-LIMIT, LIMIT]`` (by the interval analysis :class:`~voxcegar.core.model.Bounds`, which
covers every valuation, reachable or not, as NuSMV evaluates them), or raises
:class:`ModelNotSupported` naming the value it cannot fit. A model that already fits is
returned unchanged (the same object).

Two exact transformations do the work:

* **Offsets.** A state variable or input whose range ``lo..hi`` does not fit but whose
  width does becomes ``0..hi-lo`` with the offset ``lo``: every read of it becomes
  ``v + lo`` (then squashed, below), its init values and next options are shifted by
  ``-lo``, and the backend adds ``lo`` back to the trace.
* **Squashing.** ``squash(e, L, H)`` is an expression ``t`` with ``t = e`` where
  ``L <= e <= H``, ``t < L`` where ``e < L`` and ``t > H`` where ``e > H``. Such a ``t``
  compares with any value in ``[L, H]`` exactly as ``e`` does, so each side of a comparison
  is squashed into the other side's interval, a next option into its variable's range (the
  emitter's range check then sees exactly the out-of-range successors ``e`` has), an
  integer in a boolean context into ``[0, 0]``, a ``Lookup`` index into the table's
  positions. It pushes through constants (clamped to ``[L - 1, H + 1]``), table entries
  (likewise), ``+``, ``-``, negation, multiplication by a constant, ``Ite`` and ``Case``;
  the rules are in :meth:`_Fitter.sq`. Where no window is known (a value that must be
  exact) or the operator does not admit one (``x * y`` of two variables, ``/`` and ``mod``
  of a dividend that does not fit), the model is refused.

The rewrite is pure IR, so the tests check it with the reference evaluator.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from voxcegar.core.backend import ModelNotSupported
from voxcegar.core.model import (kind_of, And, Binary, BoolType, Bounds, Case, Const, Expr,
                                 IntType, Ite, Lookup, Model, Neg, Not, Or, Var, children, evaluate)
from voxcegar.core.model_text import format_expr

#: the largest magnitude of any value in an emitted model (NuSMV 2.5.4: 32-bit signed ``int``)
LIMIT = 2**31 - 1
#: the widest range a shifted variable may have (room for the emitter's widening by one)
WIDTH_LIMIT = 2**30

BOOL, INT = "bool", "int"


def fits(lo: int, hi: int) -> bool:
    return -LIMIT <= lo and hi <= LIMIT


@dataclass
class Fitted:
    """A model that fits, and the offsets to add back to its values (IR name -> offset)."""

    model: Model
    offsets: dict[str, int] = field(default_factory=dict)


def _cdiv(a: int, b: int) -> int:
    return -((-a) // b)


class _Fitter:
    """Works on the *shifted* model: a shifted variable ``v`` there holds ``v - off``, and every read
    of it has been replaced by ``v + off`` (:meth:`subst`), so expressions keep their IR values."""

    def __init__(self, model: Model, offsets: dict[str, int], types: dict[str, object]) -> None:
        self.orig = model
        self.offsets = offsets
        self.sub_memo: dict[int, tuple[Expr, Expr]] = {}
        state = {n: types.get(n, t) for n, t in model.state.items()}
        inputs = {n: types.get(n, t) for n, t in model.inputs.items()}
        defines = {n: self.subst(e) for n, e in model.defines.items()}
        self.m = Model(model.name, state, inputs, defines)
        self.b = Bounds(self.m)
        self.nb = self.b  # intervals of rewritten expressions (same model: same names, same types)
        self.kinds: dict[str, str] = {}
        self.deep: dict[int, tuple[Expr, bool]] = {}
        self.def_cache: dict[tuple[str, int | None, int | None], Expr] = {}
        self.keep_defines: dict[str, Expr] = {}

    # ---------------------------------------------------------- analysis

    def subst(self, e: Expr) -> Expr:
        """``e`` with each read of a shifted variable ``v`` replaced by ``v + off`` (same value)."""
        if not self.offsets:
            return e
        hit = self.sub_memo.get(id(e))
        if hit is not None:
            return hit[1]
        if isinstance(e, Var):
            off = self.offsets.get(e.name)
            out: Expr = e if off is None else Binary("+", e, Const(off))
        elif isinstance(e, Const):
            out = e
        elif isinstance(e, Not):
            out = Not(self.subst(e.arg))
        elif isinstance(e, Neg):
            out = Neg(self.subst(e.arg))
        elif isinstance(e, Binary):
            out = Binary(e.op, self.subst(e.left), self.subst(e.right))
        elif isinstance(e, And):
            out = And(tuple(self.subst(a) for a in e.args))
        elif isinstance(e, Or):
            out = Or(tuple(self.subst(a) for a in e.args))
        elif isinstance(e, Ite):
            out = Ite(self.subst(e.cond), self.subst(e.then), self.subst(e.other))
        elif isinstance(e, Case):
            out = Case(tuple((self.subst(c), self.subst(v)) for c, v in e.branches), self.subst(e.default))
        elif isinstance(e, Lookup):
            out = Lookup(e.table, self.subst(e.index), e.default)
        else:
            raise TypeError(f"not an expression: {e!r}")
        self.sub_memo[id(e)] = (e, out)
        return out

    def kind(self, e: Expr) -> str:
        return kind_of(e, self.m, self.kinds)

    def deep_fit(self, e: Expr) -> bool:
        """Every node of ``e``, through defines, has an interval that fits."""
        hit = self.deep.get(id(e))
        if hit is not None:
            return hit[1]
        stack: list[tuple[Expr, bool]] = [(e, False)]  # iterative post-order: trees can be deep
        while stack:
            x, done = stack.pop()
            if id(x) in self.deep:
                continue
            kids = children(x)
            if isinstance(x, Var) and x.name in self.m.defines:
                kids = (self.m.defines[x.name],)
            if not done and kids:
                stack.append((x, True))
                stack.extend((k, False) for k in kids)
                continue
            ok = fits(*self.b(x)) and all(self.deep[id(k)][1] for k in kids)  # a Lookup's spans its table
            self.deep[id(x)] = (x, ok)
        return self.deep[id(e)][1]

    def bounds(self, e: Expr) -> tuple[int, int]:
        return self.b(e)

    def refuse(self, e: Expr, why: str) -> ModelNotSupported:
        lo, hi = self.bounds(e)
        return ModelNotSupported(
            f"NuSMV 2.5.4 integers are 32-bit (at most {LIMIT} in magnitude): "
            f"{why}: {format_expr(e, 4)} (values {lo}..{hi})")

    # ---------------------------------------------------------- linear forms

    def lin(self, e: Expr, k: int, atoms: dict[int, list], const: list[int]) -> None:
        """Add ``k * e`` to ``atoms`` (id -> [atom, coefficient]) and ``const`` (a one-element sum)."""
        if isinstance(e, Const) and not isinstance(e.value, bool):
            const[0] += k * int(e.value)
        elif isinstance(e, Binary) and e.op in ("+", "-"):
            self.lin(e.left, k, atoms, const)
            self.lin(e.right, k if e.op == "+" else -k, atoms, const)
        elif isinstance(e, Neg):
            self.lin(e.arg, -k, atoms, const)
        elif isinstance(e, Binary) and e.op == "*" and isinstance(e.right, Const) and not isinstance(e.right.value, bool):
            self.lin(e.left, k * int(e.right.value), atoms, const)
        elif isinstance(e, Binary) and e.op == "*" and isinstance(e.left, Const) and not isinstance(e.left.value, bool):
            self.lin(e.right, k * int(e.left.value), atoms, const)
        elif (isinstance(e, Var) and e.name in self.m.defines and self.kind(e) == INT
              and not self.deep_fit(e)):
            self.lin(self.m.defines[e.name], k, atoms, const)  # inlined: it is squashed where read
        else:
            slot = atoms.setdefault(id(e), [e, 0])
            slot[1] += k

    def linear(self, e: Expr, c: int = 0) -> Expr:
        """``e + c`` with its constants summed (offsets cancel) and, where one term can take it (a
        table, a case, an if), the constant pushed into that term."""
        atoms: dict[int, list] = {}
        const = [c]
        self.lin(e, 1, atoms, const)
        terms = [(a, k) for a, k in atoms.values() if k != 0]
        total = const[0]
        if total != 0:
            for i, (a, k) in enumerate(terms):
                if k in (1, -1) and isinstance(a, (Ite, Case, Lookup)):
                    terms[i] = (self.shift(a, total * k), k)
                    total = 0
                    break
        out: Expr | None = None
        for a, k in terms:
            t = a if k == 1 else Neg(a) if k == -1 else Binary("*", Const(k), a)
            out = t if out is None else Binary("+", out, t)
        if out is None:
            return Const(total)
        return out if total == 0 else Binary("+", out, Const(total))

    def shift(self, e: Expr, c: int) -> Expr:
        """An expression equal to ``e + c``, the constant pushed into branches and tables."""
        if c == 0:
            return e
        if isinstance(e, Ite):
            return Ite(e.cond, self.shift(e.then, c), self.shift(e.other, c))
        if isinstance(e, Case):
            return Case(tuple((b, self.shift(v, c)) for b, v in e.branches), self.shift(e.default, c))
        if isinstance(e, Lookup):
            return Lookup(tuple(v + c for v in e.table), e.index, e.default + c)
        if isinstance(e, Const):
            return Const(int(e.value) + c)
        return self.linear(e, c)

    # ---------------------------------------------------------- rewriting

    def rw(self, e: Expr) -> Expr:
        """``e`` rewritten so that it fits: the same truth value (booleans), the same value (integers)."""
        if self.deep_fit(e):
            return e
        if self.kind(e) == INT:
            return self.sq(self.linear(e), None, None)
        if isinstance(e, Var):  # a boolean define over wide values: kept, its body rewritten
            if e.name not in self.keep_defines:
                self.keep_defines[e.name] = TRUE_PLACEHOLDER
                self.keep_defines[e.name] = self.rw(self.m.defines[e.name])
            return e
        if isinstance(e, Not):
            return Not(self.rw_b(e.arg))
        if isinstance(e, And):
            return And(tuple(self.rw_b(a) for a in e.args))
        if isinstance(e, Or):
            return Or(tuple(self.rw_b(a) for a in e.args))
        if isinstance(e, Ite):
            return Ite(self.rw_b(e.cond), self.rw_b(e.then), self.rw_b(e.other))
        if isinstance(e, Case):
            return Case(tuple((self.rw_b(c), self.rw_b(v)) for c, v in e.branches), self.rw_b(e.default))
        if isinstance(e, Const):
            return e
        assert isinstance(e, Binary)
        if e.op in ("->", "<->") or (self.kind(e.left) == BOOL and self.kind(e.right) == BOOL):
            return Binary(e.op, self.rw_b(e.left), self.rw_b(e.right))
        # an integer comparison a op b is (a - b) op 0: offsets cancel in a - b, and the difference
        # is squashed into [0, 0], which keeps its sign and its zero
        op = e.op
        atoms: dict[int, list] = {}
        const = [0]
        self.lin(Binary("-", e.left, e.right), 1, atoms, const)
        terms = [(a, k) for a, k in atoms.values() if k != 0]
        if len(terms) == 1 and terms[0][1] not in (1, -1):
            # k * a + C op 0 with one term: divide by k (an integer a compares with a rounded bound)
            a, k = terms[0]
            c = const[0]
            if k < 0:
                k, c, op = -k, -c, _FLIP[op]
            r_num = -c  # a op r_num / k
            if op in ("=", "!="):
                if r_num % k:
                    return Const(op == "!=")
                bound = r_num // k
            elif op in ("<", ">="):
                bound = _cdiv(r_num, k)   # a < r  <=>  a < ceil(r)
            else:
                bound = r_num // k        # a <= r <=> a <= floor(r)
            d = self.sq(self.linear(a, -bound), 0, 0)
            return Binary(op, d, Const(0))
        d = self.sq(self.linear(Binary("-", e.left, e.right)), 0, 0)
        return Binary(op, d, Const(0))

    def rw_b(self, e: Expr) -> Expr:
        """``e`` in a boolean context: an integer there is only compared with 0."""
        if self.kind(e) == INT:
            return self.sq(self.linear(e), 0, 0)
        return self.rw(e)

    def sqh(self, e: Expr, L: int | None, H: int | None) -> Expr:
        """A squash whose interval stays within ``[L - 1, H + 1]`` (an operand of a sum or product:
        an exact operand that fits can still make the result overflow)."""
        t = self.sq(e, L, H)
        lo, hi = self.nb(t)
        conds = []
        if L is not None and lo < L - 1:
            conds.append((Binary("<", t, Const(L)), Const(L - 1)))
        if H is not None and hi > H + 1:
            conds.append((Binary(">", t, Const(H)), Const(H + 1)))
        if not conds or not all(fits(v, v) for v in (L if L is not None else 0, H if H is not None else 0)):
            return t
        return Case(tuple(conds), t)  # the clamp itself is a squash

    # over 80 lines: one rule per IR operator, each next to its argument; split, they would read apart
    def sq(self, e: Expr, L: int | None, H: int | None) -> Expr:
        """A squash of integer ``e`` into ``[L, H]`` (None: that side unbounded) that fits.

        The contract: ``t = e`` where ``L <= e <= H``, ``t < L`` where ``e < L``, ``t > H`` where
        ``e > H``. The exact value always qualifies, a constant or table entry clamped to
        ``[L - 1, H + 1]`` does, and the rules below keep it through each operator.
        """
        if self.deep_fit(e):
            return e
        if self.kind(e) == BOOL:
            return self.rw(e)
        lo, hi = self.bounds(e)
        if L is not None and hi < L:
            return Const(L - 1)  # always below the window
        if H is not None and lo > H:
            return Const(H + 1)
        if L is not None and L <= lo:
            L = None  # never below: that side needs nothing
        if H is not None and H >= hi:
            H = None

        def clamp(v: int, where: Expr) -> int:
            if L is not None and v < L:
                v = L - 1
            if H is not None and v > H:
                v = H + 1
            if not fits(v, v):
                raise self.refuse(where, f"the value {v} must be exact here")
            return v

        if isinstance(e, Const):
            return Const(clamp(int(e.value), e))
        if isinstance(e, Var):
            if e.name in self.m.defines:
                key = (e.name, L, H)
                if key not in self.def_cache:
                    self.def_cache[key] = self.sq(self.linear(self.m.defines[e.name]), L, H)
                return self.def_cache[key]
            raise self.refuse(e, "a variable that does not fit")  # cannot happen: shifted or refused
        if isinstance(e, Neg):
            return Neg(self.sq(e.arg, None if H is None else -H, None if L is None else -L))
        if isinstance(e, Binary):
            x, y = e.left, e.right
            (xl, xh), (yl, yh) = self.bounds(x), self.bounds(y)
            if e.op == "+":  # each side into [L - other's max, H - other's min]
                return Binary("+", self.sqh(x, None if L is None else L - yh, None if H is None else H - yl),
                              self.sqh(y, None if L is None else L - xh, None if H is None else H - xl))
            if e.op == "-":  # x + (-y)
                return Binary("-", self.sqh(x, None if L is None else L + yl, None if H is None else H + yh),
                              self.sqh(y, None if H is None else xl - H, None if L is None else xh - L))
            if e.op == "*" and (isinstance(x, Const) or isinstance(y, Const)):
                first = isinstance(x, Const)
                k, other = (int(x.value), y) if first else (int(y.value), x)  # type: ignore[union-attr]
                if k == 0:
                    return Const(0)
                if not fits(k, k):
                    raise self.refuse(e, f"the factor {k} must be exact here")
                if k > 0:
                    w = (None if L is None else _cdiv(L, k), None if H is None else H // k)
                else:
                    w = (None if H is None else _cdiv(H, k), None if L is None else L // k)
                if w[0] is not None and w[1] is not None and w[1] < w[0]:
                    w = (w[0], w[0])  # no multiple of k in [L, H]: only below / above matters
                o2 = self.sqh(other, *w)
                return Binary("*", Const(k), o2) if first else Binary("*", o2, Const(k))
            raise self.refuse(e, f"no exact 32-bit form for '{e.op}' of these operands")
        if isinstance(e, Ite):
            return Ite(self.rw_b(e.cond), self.sq(e.then, L, H), self.sq(e.other, L, H))
        if isinstance(e, Case):
            return Case(tuple((self.rw_b(c), self.sq(v, L, H)) for c, v in e.branches),
                        self.sq(e.default, L, H))
        if isinstance(e, Lookup):
            n = len(e.table)
            if n == 0:
                return Const(clamp(e.default, e))
            idx = self.sq(self.linear(e.index), 0, n - 1)
            ilo, ihi = self.bounds(e.index)
            # entries the index never reaches are never read: any fitting value will do
            table = tuple(clamp(v, e) if ilo <= i <= ihi else 0 for i, v in enumerate(e.table))
            default = clamp(e.default, e) if (ilo < 0 or ihi >= n) else 0
            return Lookup(table, idx, default)
        raise self.refuse(e, "cannot fit")


TRUE_PLACEHOLDER = Const(True)
_FLIP = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "=": "=", "!=": "!="}


def fit_model(model: Model) -> Fitted:
    """``model`` itself when every value fits NuSMV's integers, else an equivalent model that fits."""
    offsets: dict[str, int] = {}
    types: dict[str, object] = {}
    for n, t in list(model.state.items()) + list(model.inputs.items()):
        lo, hi = t.span()
        if not fits(lo, hi):
            if hi - lo > WIDTH_LIMIT:
                raise ModelNotSupported(
                    f"NuSMV 2.5.4 integers are 32-bit (at most {LIMIT} in magnitude): "
                    f"variable {n} has the range {lo}..{hi} ({hi - lo + 1} values), too wide to shift "
                    f"into 0..{WIDTH_LIMIT}")
            offsets[n] = lo
            types[n] = IntType(0, hi - lo)
    f = _Fitter(model, offsets, types)
    init_vals = {v: [int(evaluate(o, {}, model)) for o in opts] for v, opts in model.init.items()}
    nexts = {v: [f.subst(o) for o in opts] for v, opts in model.next.items()}
    invs = {n: f.subst(e) for n, e in model.invariants.items()}
    if (not offsets and all(fits(x, x) for vals in init_vals.values() for x in vals)
            and all(f.deep_fit(e) for e in list(f.m.defines.values()) + list(invs.values())
                    + [o for opts in nexts.values() for o in opts])):
        return Fitted(model)
    init: dict[str, tuple[Expr, ...]] = {}
    for v, vals in init_vals.items():
        off = offsets.get(v, 0)
        out_vals: list[Expr] = []
        for val in vals:
            if not fits(val - off, val - off):
                raise ModelNotSupported(f"NuSMV 2.5.4 integers are 32-bit (at most {LIMIT} in magnitude); "
                                        f"the initial value {val} of {v}")
            out_vals.append(Const(bool(val)) if isinstance(model.state[v], BoolType) else Const(val - off))
        init[v] = tuple(out_vals)
    nxt: dict[str, tuple[Expr, ...]] = {}
    for v, opts in nexts.items():
        t = model.state[v]
        out = []
        for o in opts:
            if isinstance(t, BoolType):
                out.append(f.rw_b(o))
                continue
            lo, hi = t.span()
            off = offsets.get(v, 0)
            if off == 0 and f.deep_fit(o):
                out.append(o)
            else:  # the written value o - off, squashed into the written range (the range check
                # then fails exactly where o leaves lo..hi)
                out.append(f.sq(f.linear(o, -off), lo - off, hi - off))
        nxt[v] = tuple(out)
    invariants = {n: f.rw_b(e) for n, e in invs.items()}
    defines: dict[str, Expr] = {}
    for n, body in f.m.defines.items():
        if f.deep_fit(body):
            defines[n] = body
        elif f.kind(body) == BOOL:
            f.rw(Var(n))
    defines.update(f.keep_defines)  # an integer define that does not fit is inlined where read
    out_model = Model(model.name, dict(f.m.state), dict(f.m.inputs), defines, init, nxt, invariants,
                      dict(model.meta))
    _check(out_model)
    return Fitted(out_model, offsets)


def _check(out: Model) -> None:
    """Every node of the fitted model fits (the rewrite's own guarantee, checked)."""
    b = Bounds(out)
    stack: list[Expr] = (list(out.defines.values()) + list(out.invariants.values())
                         + [e for o in out.next.values() for e in o] + [e for o in out.init.values() for e in o])
    seen: set[int] = set()
    while stack:
        x = stack.pop()
        if id(x) in seen:
            continue
        seen.add(id(x))
        lo, hi = b(x)
        if not fits(lo, hi):
            raise ModelNotSupported(
                f"NuSMV 2.5.4 integers are 32-bit (at most {LIMIT} in magnitude): "
                f"no exact 32-bit form for {format_expr(x, 4)} (values {lo}..{hi})")
        stack.extend(children(x))
    for t in list(out.state.values()) + list(out.inputs.values()):
        if not fits(*t.span()):
            raise ModelNotSupported(f"NuSMV 2.5.4 integers are 32-bit: a range {t} does not fit")
