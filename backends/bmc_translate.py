"""IR expressions -> pySMT bit-vector terms, and the one width that makes them exact.

The width comes from :meth:`voxcegar.core.model.Bounds.all_spans` (every subexpression's
interval), so no subexpression can overflow: two's-complement arithmetic is then exact, and
``BVSDiv``/``BVSRem`` truncate toward zero exactly like the IR's ``/`` and ``mod``
(docs/bmc.md, "Translation").
"""

from __future__ import annotations

from typing import Any

from pysmt.typing import BOOL, BVType

from voxcegar.core.model import (And, Binary, Bounds, BoolType, Case, Const, Expr, Ite, Lookup, Model, Neg, Not,
                                 Or, Var, lookup_runs)


# ---------------------------------------------------------------- widths


def _signed_bits(v: int) -> int:
    return (v if v >= 0 else -v - 1).bit_length() + 1


def model_width(model: Model) -> tuple[int, Bounds]:
    """The bit-vector width that holds every subexpression's interval, plus one bit of headroom."""
    bd = Bounds(model)
    bits = 2
    for lo, hi in bd.all_spans():
        bits = max(bits, _signed_bits(lo), _signed_bits(hi))
    return bits + 1, bd


# ---------------------------------------------------------------- translation


class Translator:
    """IR expressions -> pySMT terms over one frame of symbols (bool sort or signed BV of ``width``)."""

    def __init__(self, model: Model, mgr: Any, width: int, bounds: Bounds) -> None:
        self.model = model
        self.mgr = mgr
        self.width = width
        self.bounds = bounds
        self.types = mgr.env.stc  # this environment's type checker (FNode.get_type() asks the global one)
        self.consts: dict[int, Any] = {}
        self.bool_vars = {n for n, t in list(model.state.items()) + list(model.inputs.items())
                          if isinstance(t, BoolType)}

    # -------------------------------------------------- frames

    def frame(self, tag: str, names: list[str]) -> dict[str, Any]:
        """Fresh symbols ``<name>@<tag>`` for ``names`` (bool or BV sort by their type)."""
        out = {}
        for n in names:
            typ = BOOL if n in self.bool_vars else BVType(self.width)
            out[n] = self.mgr.Symbol(f"{n}@{tag}", typ)
        return out

    def domain(self, frame: dict[str, Any]) -> list[Any]:
        """Range constraints of the symbols of ``frame``."""
        m = self.mgr
        out = []
        for n, sym in frame.items():
            if n in self.bool_vars:
                continue
            lo, hi = self.model.type_of(n).span()
            out.append(m.BVSLE(self.c(lo), sym))
            out.append(m.BVSLE(sym, self.c(hi)))
        return out

    def outside(self, x: Any, lo: int, hi: int) -> Any:
        """``x < lo or hi < x`` (signed): the integer term ``x`` leaves the range lo..hi."""
        return self.mgr.Or(self.mgr.BVSLT(x, self.c(lo)), self.mgr.BVSLT(self.c(hi), x))

    # -------------------------------------------------- terms

    def c(self, v: int) -> Any:
        t = self.consts.get(v)
        if t is None:
            t = self.consts[v] = self.mgr.SBV(v, self.width)
        return t

    def is_bool(self, t: Any) -> bool:
        return self.types.get_type(t).is_bool_type()

    def as_int(self, t: Any) -> Any:
        return self.mgr.Ite(t, self.c(1), self.c(0)) if self.is_bool(t) else t

    def as_bool(self, t: Any) -> Any:
        return t if self.is_bool(t) else self.mgr.Not(self.mgr.Equals(t, self.c(0)))

    def term(self, e: Expr, env: dict[str, Any], memo: dict[Any, Any]) -> Any:
        """The term of ``e``; ``env`` maps state/input names to symbols; ``memo`` is per frame."""
        k = id(e)
        r = memo.get(k)
        if r is None:
            r = memo[k] = self._t(e, env, memo)
        return r

    def _t(self, x: Expr, env: dict[str, Any], memo: dict[Any, Any]) -> Any:
        m = self.mgr
        T = lambda y: self.term(y, env, memo)  # noqa: E731
        if isinstance(x, Const):
            if isinstance(x.value, bool):
                return m.TRUE() if x.value else m.FALSE()
            return self.c(int(x.value))
        if isinstance(x, Var):
            if x.name in env:
                return env[x.name]
            key = ("define", x.name)
            if key not in memo:
                memo[key] = T(self.model.defines[x.name])
            return memo[key]
        if isinstance(x, Not):
            return m.Not(self.as_bool(T(x.arg)))
        if isinstance(x, Neg):
            return m.BVNeg(self.as_int(T(x.arg)))
        if isinstance(x, And):
            return m.And([self.as_bool(T(a)) for a in x.args])
        if isinstance(x, Or):
            return m.Or([self.as_bool(T(a)) for a in x.args])
        if isinstance(x, Binary):
            return self._binary(x, T)
        if isinstance(x, Ite):
            return self._ite(self.as_bool(T(x.cond)), T(x.then), T(x.other))
        if isinstance(x, Case):
            out = T(x.default)
            for cnd, val in reversed(x.branches):
                out = self._ite(self.as_bool(T(cnd)), T(val), out)
            return out
        if isinstance(x, Lookup):
            return self._lookup(x, self.as_int(T(x.index)))
        raise TypeError(f"cannot translate {x!r}")

    def _ite(self, c: Any, a: Any, b: Any) -> Any:
        if self.is_bool(a) and self.is_bool(b):
            return self.mgr.Ite(c, a, b)
        return self.mgr.Ite(c, self.as_int(a), self.as_int(b))

    def _binary(self, x: Binary, T: Any) -> Any:  # operator dispatch: one branch per IR operator
        m = self.mgr
        a, b = T(x.left), T(x.right)
        op = x.op
        if op in ("->", "<->"):
            a, b = self.as_bool(a), self.as_bool(b)
            return m.Implies(a, b) if op == "->" else m.Iff(a, b)
        if op in ("=", "!="):
            if self.is_bool(a) and self.is_bool(b):
                eq = m.Iff(a, b)
            else:
                eq = m.Equals(self.as_int(a), self.as_int(b))
            return eq if op == "=" else m.Not(eq)
        a, b = self.as_int(a), self.as_int(b)
        if op == "+":
            return m.BVAdd(a, b)
        if op == "-":
            return m.BVSub(a, b)
        if op == "*":
            return m.BVMul(a, b)
        if op == "/":
            return m.BVSDiv(a, b)   # truncates toward zero, like the IR
        if op == "mod":
            return m.BVSRem(a, b)   # sign of the dividend, like the IR
        if op == "<":
            return m.BVSLT(a, b)
        if op == "<=":
            return m.BVSLE(a, b)
        if op == ">":
            return m.BVSGT(a, b)
        if op == ">=":
            return m.BVSGE(a, b)
        raise TypeError(f"unknown operator {op!r}")

    def _lookup(self, x: Lookup, idx: Any) -> Any:
        """A balanced comparison tree over the runs of equal values, restricted to the index range."""
        runs = lookup_runs(x, *self.bounds(x.index))
        if not runs:  # empty index range (cannot happen: bounds are non-empty)
            return self.c(x.default)
        m = self.mgr

        def tree(lo: int, hi: int) -> Any:  # runs[lo:hi]
            if hi - lo == 1:
                return self.c(runs[lo][2])
            mid = (lo + hi) // 2
            return m.Ite(m.BVSLT(idx, self.c(runs[mid][0])), tree(lo, mid), tree(mid, hi))

        return tree(0, len(runs))
