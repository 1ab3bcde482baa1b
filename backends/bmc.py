"""Bounded model checking with real proofs, over pySMT bit-vectors (any installed solver).

The model IR is translated into signed bit-vector formulas of one width, chosen
from :func:`voxcegar.core.model.bounds` so that no subexpression can overflow:
two's-complement arithmetic is then exact, and ``BVSDiv``/``BVSRem`` truncate
toward zero exactly like the IR's ``/`` and ``mod``.

Engines, interleaved per depth k = 0, 1, 2, ...:

* **BMC (base case).** One incremental solver holds the unrolled path
  s_0 .. s_k. The bad-state condition is asserted once, on a separate copy
  (S*, I*) of the state and inputs; the check at depth k assumes a literal
  ``l_k -> S* = s_k``. The heavy part of the model (tables, the environment)
  is therefore translated once, not once per step, and the solver keeps what
  it learned about it. Depths are checked in increasing order, so the first
  counterexample found is a shortest one.
* **k-induction (step case)** with the simple-path constraint: a second
  incremental solver holds an arbitrary path u_0 .. u_k of pairwise distinct
  in-domain states on which the property holds before u_k, and asks whether
  it can fail at u_k. UNSAT (with no counterexample of length <= k + 1) proves
  the invariants. Because a simple path cannot be longer than the number of
  states, this always closes on a finite-state model.
* **Completeness threshold.** When the state space is small (``threshold_states``)
  the backend explores the state graph explicitly with the reference evaluator
  and takes the largest BFS distance D of any reachable state. Every reachable
  state is reached by a path of length <= D and the inputs of the last step are
  free, so no counterexample at depths 0..D proves the invariants.

The 0-step case is asked on the base solver itself (the bad copy without a
link). When a threshold is known, later step cases are skipped. The base
solver and its path are kept for the next check with the same transition part
(the refinement loop changes only the environment): each check's bad copy lives
in its own push/pop scope.

See docs/bmc.md for the soundness arguments. A run that stops at ``max_depth``
or on the timeout is UNKNOWN with the depth reached; never SAFE.
"""

from __future__ import annotations

import itertools
import threading
import time
from typing import Any, Optional

import numpy as np

from voxcegar.core.backend import Backend
from voxcegar.core.hookspecs import hookimpl
from voxcegar.core.model import (And, Binary, Bounds, BoolType, Case, Const, Expr, Ite,
                                 Lookup, Model, Neg, Not, Or, Var, evaluate, free_names)
from voxcegar.core.result import (BackendError, CheckResult, ProgressFn, Proof, Trace, Verdict,
                                  replay)



# ---------------------------------------------------------------- solvers


def installed_solvers() -> dict[str, str]:
    """name -> version for every pySMT solver usable here (empty if pySMT is missing)."""
    try:
        from pysmt.environment import Environment
    except ImportError:
        return {}
    names = sorted(Environment().factory.all_solvers())
    return {n: _solver_version(n) for n in names}


def _solver_version(name: str) -> str:
    try:
        if name == "z3":
            import z3
            return z3.get_version_string()
        if name == "cvc5":
            import cvc5
            return str(getattr(cvc5, "__version__", "?"))
        if name == "msat":
            import mathsat
            return str(mathsat.msat_get_version())
    except Exception:  # a version string is cosmetic; never fail on it
        return "?"
    return "?"


# ---------------------------------------------------------------- widths


def _signed_bits(v: int) -> int:
    return (v if v >= 0 else -v - 1).bit_length() + 1


def _all_exprs(model: Model) -> list[Expr]:
    out = list(model.defines.values()) + list(model.invariants.values())
    out += [e for o in model.init.values() for e in o]
    out += [e for o in model.next.values() for e in o]
    return out


def model_width(model: Model) -> tuple[int, Bounds]:
    """The bit-vector width that holds every subexpression's interval, plus one bit of headroom."""
    bd = Bounds(model)
    bits = 2
    for t in list(model.state.values()) + list(model.inputs.values()):
        lo, hi = t.span()
        bits = max(bits, _signed_bits(lo), _signed_bits(hi))
    for e in _all_exprs(model):
        bd(e)
    for lo, hi in bd.memo.values():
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
        self.consts: dict[int, Any] = {}
        self.bool_vars = {n for n, t in list(model.state.items()) + list(model.inputs.items())
                          if isinstance(t, BoolType)}

    # -------------------------------------------------- frames

    def frame(self, tag: str, names: list[str]) -> dict[str, Any]:
        """Fresh symbols ``<name>@<tag>`` for ``names`` (bool or BV sort by their type)."""
        from pysmt.typing import BOOL, BVType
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

    # -------------------------------------------------- terms

    def c(self, v: int) -> Any:
        t = self.consts.get(v)
        if t is None:
            t = self.consts[v] = self.mgr.SBV(v, self.width)
        return t

    def is_bool(self, t: Any) -> bool:
        return t.get_type().is_bool_type()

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

    def _binary(self, x: Binary, T: Any) -> Any:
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
        ilo, ihi = self.bounds(x.index)
        n = len(x.table)
        runs: list[list[int]] = []  # [start, value] of maximal runs over ilo..ihi

        def add(start: int, value: int) -> None:
            if not runs or runs[-1][1] != value:
                runs.append([start, value])

        if ilo < 0:
            add(ilo, x.default)
        for i in range(max(ilo, 0), min(ihi, n - 1) + 1):
            add(i, x.table[i])
        if ihi >= n:
            add(max(n, ilo), x.default)
        if not runs:  # empty table and index range (cannot happen: bounds are non-empty)
            return self.c(x.default)
        m = self.mgr

        def tree(lo: int, hi: int) -> Any:  # runs[lo:hi]
            if hi - lo == 1:
                return self.c(runs[lo][1])
            mid = (lo + hi) // 2
            return m.Ite(m.BVSLT(idx, self.c(runs[mid][0])), tree(lo, mid), tree(mid, hi))

        return tree(0, len(runs))


# ---------------------------------------------------------------- state graph (threshold)


def _domain_values(t: Any) -> np.ndarray:
    lo, hi = t.span()
    return np.arange(lo, hi + 1, dtype=np.int64)


def _support(model: Model, exprs: list[Expr]) -> set[str]:
    seen: set[str] = set()
    out: set[str] = set()
    stack = [n for e in exprs for n in free_names(e)]
    while stack:
        n = stack.pop()
        if n in seen:
            continue
        seen.add(n)
        if n in model.defines:
            stack.extend(free_names(model.defines[n]))
        else:
            out.add(n)
    return out


_DIAMETERS: dict[Any, Optional[int]] = {}


def _transition_key(model: Model) -> Any:
    """Everything the state graph depends on: state and input types, init, next, and the defines next reads."""
    seen: set[str] = set()
    stack = [n for o in model.next.values() for e in o for n in free_names(e)]
    while stack:
        n = stack.pop()
        if n in model.defines and n not in seen:
            seen.add(n)
            stack.extend(free_names(model.defines[n]))
    return (tuple(model.state.items()), tuple(model.inputs.items()), tuple(model.init.items()),
            tuple(model.next.items()), tuple((n, model.defines[n]) for n in sorted(seen)))


def cached_diameter(model: Model, state_limit: int, deadline: Optional[float] = None) -> Optional[int]:
    """:func:`reachability_diameter`, remembered for models with the same transition part.

    The refinement loop changes only the environment between checks, never the
    behaviour, so the state graph is explored once per scenario.
    """
    key = (_transition_key(model), state_limit)
    if key in _DIAMETERS:
        return _DIAMETERS[key]
    d = reachability_diameter(model, state_limit, deadline=deadline)
    if d is not None or deadline is None or time.perf_counter() < deadline:
        if len(_DIAMETERS) >= 16:
            _DIAMETERS.pop(next(iter(_DIAMETERS)))
        _DIAMETERS[key] = d
    return d


def reachability_diameter(model: Model, state_limit: int, input_limit: int = 4096,
                          deadline: Optional[float] = None) -> Optional[int]:
    """The largest BFS distance from the initial states of any reachable state, or None.

    Exact: the states are explored with the reference evaluator, every next-option and
    every value of the inputs that ``next`` reads. Transitions whose value leaves a
    variable's range are dropped (the SMT encoding drops them too; such steps are
    reported separately as a model error). None when the state space or the inputs
    are over the limits, or the deadline passes.
    """
    svars = list(model.state)
    radix = [model.state[v].size() for v in svars]
    total = 1
    for r in radix:
        total *= r
    if total > state_limit:
        return None
    nxt_inputs = sorted(_support(model, [e for o in model.next.values() for e in o]) & set(model.inputs))
    n_in = 1
    for n in nxt_inputs:
        n_in *= model.inputs[n].size()
    if n_in > input_limit:
        return None
    los = np.array([model.state[v].span()[0] for v in svars], dtype=np.int64)
    his = np.array([model.state[v].span()[1] for v in svars], dtype=np.int64)
    stride = np.ones(len(svars), dtype=np.int64)
    for i in range(len(svars) - 2, -1, -1):
        stride[i] = stride[i + 1] * radix[i + 1]
    if nxt_inputs:
        mesh = np.meshgrid(*[_domain_values(model.inputs[n]) for n in nxt_inputs], indexing="ij")
        icols = {n: g.ravel()[None, :] for n, g in zip(nxt_inputs, mesh)}
    else:
        icols = {}
    init_vals = [sorted({int(evaluate(o, {}, model)) for o in model.init[v]}) for v in svars]
    init = np.array(list(itertools.product(*init_vals)), dtype=np.int64).reshape(-1, len(svars))
    ok0 = np.all((init >= los) & (init <= his), axis=1)
    frontier = np.unique(((init[ok0] - los) * stride).sum(axis=1))
    seen = np.zeros(total, dtype=bool)
    seen[frontier] = True
    depth = 0
    while True:
        if deadline is not None and time.perf_counter() > deadline:
            return None
        env: dict[str, Any] = {v: ((frontier // stride[i]) % radix[i] + los[i])[:, None]
                               for i, v in enumerate(svars)}
        env.update(icols)
        shape = (frontier.size, max(1, n_in))
        cache: dict[str, Any] = {}
        per_var = [[np.broadcast_to(evaluate(o, env, model, cache), shape).astype(np.int64).ravel()
                    for o in model.next[v]] for v in svars]
        succ = []
        for combo in itertools.product(*per_var):
            cols = np.stack(combo, axis=1)
            ok = np.all((cols >= los) & (cols <= his), axis=1)
            succ.append(((cols[ok] - los) * stride).sum(axis=1))
        nxt = np.unique(np.concatenate(succ)) if succ else np.zeros(0, dtype=np.int64)
        nxt = nxt[~seen[nxt]]
        if nxt.size == 0:
            return depth
        seen[nxt] = True
        frontier = nxt
        depth += 1


# ---------------------------------------------------------------- the backend


class _Stop(Exception):
    """Internal: the time budget ran out."""


class BmcBackend(Backend):
    name = "bmc"
    description = ("pySMT bit-vector BMC with k-induction (simple paths) and a completeness "
                   "threshold; shortest counterexamples, any installed SMT solver")
    capabilities = frozenset({"proof", "shortest", "inputs", "choice"})
    preferred_encoding = "boxes"
    options = {
        "solver": (str, "z3", "pySMT solver name (z3, cvc5, msat, ... whichever is installed)"),
        "max_depth": (int, 100_000, "stop with UNKNOWN after checking this depth"),
        "induction": (bool, True, "run k-induction step checks (with the simple-path constraint)"),
        "threshold": (bool, True, "prove by a completeness threshold when the state space is small"),
        "threshold_states": (int, 1_000_000, "explore the state graph for the threshold up to this many states"),
        "search": (("linear", "doubling"), "linear", "depth order: linear (0, 1, 2, ...) or doubling (1, 3, 7, ... then bisect)"),
    }

    def __init__(self, **opts: Any) -> None:
        super().__init__(**opts)
        solvers = installed_solvers()
        name = self.opts["solver"]
        if name not in solvers:
            have = ", ".join(f"{n} {v}" for n, v in solvers.items()) or "none"
            raise ValueError(f"backend bmc: SMT solver {name!r} is not installed "
                             f"(installed pySMT solvers: {have})")
        self.solver_version = solvers[name]

    @classmethod
    def availability(cls) -> tuple[bool, str]:
        try:
            import pysmt
        except ImportError:
            return False, "pySMT is not installed (pip install pysmt z3-solver)"
        solvers = installed_solvers()
        if not solvers:
            return False, f"pySMT {pysmt.__version__} finds no SMT solver (pip install z3-solver)"
        have = ", ".join(f"{n} {v}" for n, v in solvers.items())
        return True, f"pySMT {pysmt.__version__}; solvers: {have}"

    # ------------------------------------------------------------ check

    def check(self, model: Model, *, timeout: Optional[float] = None,
              progress: Optional[ProgressFn] = None) -> CheckResult:
        from pysmt.environment import Environment, pop_env, push_env
        model.validate()
        width, bounds = model_width(model)
        key = (_transition_key(model), self.opts["solver"])
        with _PATH_LOCK:
            global _PATH
            # a wider path than this model needs is still exact (no subexpression overflows)
            path = _PATH if _PATH is not None and _PATH.key == key and _PATH.width >= width else None
            if path is None:
                path = _PATH = _Path(key, Environment(), width + 2)  # room for later checks
            width = path.width
            path.checks += 1
            push_env(path.env)
            try:
                return _Run(self, model, path, width, bounds, timeout, progress).run()
            finally:
                pop_env()


class _Path:
    """The base solver and its unrolled path, kept for the next check with the same transition part.

    The refinement loop changes only the environment between checks: the path
    s_0..s_k (init, transitions, domains) is asserted once and reused; each check
    adds its own bad-state copy under a fresh activation literal and retires it
    (asserts the literal false) when it is done.
    """

    def __init__(self, key: Any, env: Any, width: int) -> None:
        self.key = key
        self.env = env
        self.width = width
        self.solver: Any = None
        self.states: list[dict[str, Any]] = []
        self.inputs: list[dict[str, Any]] = []
        self.checks = 0


_PATH: Optional[_Path] = None
_PATH_LOCK = threading.Lock()


class _Run:
    """One check: the two incremental solvers and their unrollings."""

    def __init__(self, backend: BmcBackend, model: Model, path: _Path, width: int, bounds: Bounds,
                 timeout: Optional[float], progress: Optional[ProgressFn]) -> None:
        self.b = backend
        self.model = model
        self.path = path
        self.env = path.env
        self.mgr = path.env.formula_manager
        self.width, self.bounds = width, bounds
        self.tag = path.checks
        self.progress = progress
        self.t0 = time.perf_counter()
        self.deadline = None if timeout is None else self.t0 + timeout
        self.timeout = timeout
        self.svars = list(model.state)
        self.ivars = list(model.inputs)
        self.stats: dict[str, Any] = {"solver": f"{backend.opts['solver']} {backend.solver_version}",
                                      "solver_calls": 0, "solver_seconds": 0.0,
                                      "base_calls": 0, "step_calls": 0}

    # ------------------------------------------------------------ solver plumbing

    def _solver(self) -> Any:
        return self.env.factory.Solver(name=self.b.opts["solver"], logic="QF_BV")

    def _solve(self, solver: Any, assumptions: list[Any], kind: str) -> bool:
        from pysmt.exceptions import SolverReturnedUnknownResultError
        left = None if self.deadline is None else self.deadline - time.perf_counter()
        if left is not None and left <= 0:
            raise _Stop()
        # per-call limits where the solver has one (reset when none: the solver may be reused)
        ms = None if left is None else max(1, int(left * 1000))
        if self.b.opts["solver"] == "z3":
            solver.z3.set("timeout", 4294967295 if ms is None else ms)
        elif self.b.opts["solver"] == "cvc5":
            solver.cvc5.setOption("tlimit-per", "0" if ms is None else str(ms))
        t = time.perf_counter()
        try:
            res = solver.solve(assumptions)
        except SolverReturnedUnknownResultError:
            if self.deadline is not None and time.perf_counter() >= self.deadline - 0.01:
                raise _Stop() from None
            raise BackendError(f"solver {self.b.opts['solver']} returned unknown") from None
        finally:
            dt = time.perf_counter() - t
            self.stats["solver_seconds"] += dt
            self.stats["solver_calls"] += 1
            self.stats[f"{kind}_calls"] += 1
            self.stats[f"{kind}_seconds"] = self.stats.get(f"{kind}_seconds", 0.0) + dt
        return bool(res)

    # ------------------------------------------------------------ formulas

    def _eq(self, a: Any, b: Any) -> Any:
        m = self.mgr
        return m.Iff(a, b) if self.tr.is_bool(a) else m.Equals(a, b)

    def _same(self, f: dict[str, Any], g: dict[str, Any]) -> Any:
        return self.mgr.And([self._eq(f[v], g[v]) for v in self.svars])

    def _bad(self, s: dict[str, Any], i: dict[str, Any]) -> tuple[Any, list[tuple[str, Any]]]:
        """(bad, parts): some invariant fails or some next option leaves its range at (s, i)."""
        m = self.mgr
        env = {**s, **i}
        memo: dict[Any, Any] = {}
        parts = [(n, m.Not(self.tr.as_bool(self.tr.term(e, env, memo))))
                 for n, e in self.model.invariants.items()]
        for v in self.svars:
            t = self.model.state[v]
            if isinstance(t, BoolType):
                continue
            lo, hi = t.span()
            for o in self.model.next[v]:
                blo, bhi = self.bounds(o)
                if lo <= blo and bhi <= hi:
                    continue
                x = self.tr.as_int(self.tr.term(o, env, memo))
                parts.append((f"!range:{v}", m.Or(m.BVSLT(x, self.tr.c(lo)), m.BVSLT(self.tr.c(hi), x))))
        return m.Or([p for _, p in parts]), parts

    def _trans(self, s: dict[str, Any], i: dict[str, Any], s2: dict[str, Any]) -> list[Any]:
        m = self.mgr
        env = {**s, **i}
        memo: dict[Any, Any] = {}
        out = []
        escapes = []
        for v in self.svars:
            opts = self.model.next[v]
            target = s2[v]
            t = self.model.state[v]
            bool_var = isinstance(t, BoolType)
            eqs = []
            for o in opts:
                x = self.tr.term(o, env, memo)
                x = self.tr.as_bool(x) if bool_var else self.tr.as_int(x)
                eqs.append(self._eq(target, x))
                if not bool_var:
                    lo, hi = t.span()
                    blo, bhi = self.bounds(o)
                    if blo < lo or bhi > hi:
                        escapes.append(m.Or(m.BVSLT(x, self.tr.c(lo)), m.BVSLT(self.tr.c(hi), x)))
            out.append(eqs[0] if len(eqs) == 1 else m.Or(eqs))
        if not escapes:
            return out
        # Totality: from a state where some option leaves its range (a model error the bad
        # condition reports) the path stutters instead of ending, so a path formula of any
        # length stays satisfiable and a range query over depths lo..hi cannot be vacuous.
        # Stuttering adds no new states, so the reachable states and their depths are unchanged.
        esc = m.Or(escapes)
        return [m.Implies(esc, self._same(s2, s)), m.Implies(m.Not(esc), m.And(out))]

    def _init(self, s: dict[str, Any]) -> list[Any]:
        m = self.mgr
        out = []
        for v in self.svars:
            bool_var = isinstance(self.model.state[v], BoolType)
            eqs = []
            for o in self.model.init[v]:
                val = int(evaluate(o, {}, self.model))
                eqs.append(s[v] if (bool_var and val) else m.Not(s[v]) if bool_var
                           else m.Equals(s[v], self.tr.c(val)))
            out.append(eqs[0] if len(eqs) == 1 else m.Or(eqs))
        return out

    # ------------------------------------------------------------ main loop

    def run(self) -> CheckResult:
        model, m = self.model, self.mgr
        te = time.perf_counter()
        width = self.width
        self.stats["width"] = width
        self.tr = Translator(model, m, width, self.bounds)
        for v in self.svars:
            lo, hi = model.state[v].span()
            for o in model.init[v]:
                if not lo <= int(evaluate(o, {}, model)) <= hi:
                    raise ValueError(f"model {model.name}: initial value of {v} is outside {lo}..{hi}")

        diameter = None
        if self.b.opts["threshold"]:
            td = time.perf_counter()
            diameter = cached_diameter(model, self.b.opts["threshold_states"], deadline=self.deadline)
            self.stats["threshold_seconds"] = time.perf_counter() - td
            self.stats["threshold"] = diameter

        # base solver: path s_0..s_k at the bottom level (reused across checks), and in a
        # pushed scope this check's copy (S*, I*) of the bad condition and its link literals
        path = self.path
        self.stats["path_reused"] = path.solver is not None
        self.stats["path_steps_reused"] = max(0, len(path.states) - 1)
        if path.solver is None:
            path.solver = self._solver()
            path.states.append(self.tr.frame("s0", self.svars))
            for f in self._init(path.states[0]) + self.tr.domain(path.states[0]):
                path.solver.add_assertion(f)
        self.base = base = path.solver
        self.states, self.inputs = path.states, path.inputs
        self.links: list[Any] = []
        self.scoped: list[Any] = []
        self.diameter = diameter
        self.star_s = self.tr.frame(f"bs{self.tag}", self.svars)
        self.star_i = self.tr.frame(f"bi{self.tag}", self.ivars)
        bad, self.bad_parts = self._bad(self.star_s, self.star_i)
        base.push()
        self.pushed = True
        for f in self.tr.domain(self.star_s) + self.tr.domain(self.star_i) + [bad]:
            self._scoped(f)
        self.stats["encode_seconds"] = time.perf_counter() - te
        try:
            return self._loop(diameter)
        finally:
            if self.pushed:
                base.pop()  # drop this check's copy; the path stays for the next check

    def _scoped(self, f: Any) -> None:
        self.base.add_assertion(f)
        self.scoped.append(f)

    def _loop(self, diameter: Optional[int]) -> CheckResult:
        self.step = None
        self.us: list[dict[str, Any]] = []
        self.ui: list[dict[str, Any]] = []
        self.uflags: list[Any] = []
        self.ubad: list[Any] = []
        max_depth = self.b.opts["max_depth"]
        doubling = self.b.opts["search"] == "doubling"
        checked = -1      # no counterexample of depth <= checked
        next_step = 0     # next k for the induction step case
        try:
            while True:
                hi = checked + 1
                if doubling and checked >= 0:
                    hi = 2 * checked + 2
                hi = min(hi, max_depth)
                if diameter is not None:
                    hi = min(hi, diameter)
                hi = max(hi, checked + 1)
                self._unroll(hi)
                if self._base_range(checked + 1, hi):
                    lo = checked + 1
                    while lo < hi:  # shortest: the least depth in lo..hi with a counterexample
                        mid = (lo + hi) // 2
                        if self._base_range(lo, mid):
                            hi = mid
                        else:
                            lo = mid + 1
                            self.stats["depth"] = mid
                    if not (self._last == (hi, hi)):
                        if not self._base_range(hi, hi):
                            raise BackendError("bmc: solver answers are inconsistent")
                    return self._counterexample(hi)
                checked = hi
                self.stats["depth"] = checked
                if self.progress is not None:
                    self.progress({"depth": checked, "solver_calls": self.stats["solver_calls"],
                                   "seconds": time.perf_counter() - self.t0})
                if diameter is not None and checked >= diameter:
                    return self._safe(Proof.THRESHOLD, diameter)
                # ---- step cases for k <= checked (k-induction with simple paths)
                while self.b.opts["induction"] and next_step <= checked and self._step_due(next_step, diameter):
                    if self._step_closes(next_step):
                        return self._safe(Proof.K_INDUCTION, next_step)
                    next_step += 1
                if checked >= max_depth:
                    return self._unknown(f"depth limit {max_depth} reached with no counterexample "
                                         f"and no proof (checked depths 0..{checked})", checked)
                if self.deadline is not None and time.perf_counter() > self.deadline:
                    raise _Stop()
        except _Stop:
            d = self.stats.get("depth", -1)
            return self._unknown(f"timeout after {self.timeout:g} s with no counterexample up to depth "
                                 f"{d} and no proof", d)

    def _unroll(self, depth: int) -> None:
        """Extend the base path to s_0..s_depth (with a link literal per state)."""
        m = self.mgr
        if len(self.states) <= depth:
            # the path lives below this check's scope: pop, extend (in chunks, for the next
            # checks too), push and restore the scope
            cap = self.diameter if self.diameter is not None else self.b.opts["max_depth"]
            target = max(depth, min(cap, len(self.states) - 1 + 32))
            self.base.pop()
            self.pushed = False
            while len(self.states) <= target:
                k = len(self.states) - 1
                i_k = self.tr.frame(f"i{k}", self.ivars)
                s_n = self.tr.frame(f"s{k + 1}", self.svars)
                for f in self._trans(self.states[k], i_k, s_n) + self.tr.domain(i_k) + self.tr.domain(s_n):
                    self.base.add_assertion(f)
                self.inputs.append(i_k)
                self.states.append(s_n)
            self.base.push()
            self.pushed = True
            for f in self.scoped:
                self.base.add_assertion(f)
        while len(self.links) <= depth:
            k = len(self.links)
            link = m.FreshSymbol(template=f"link{self.tag}_{k}_%d")
            self._scoped(m.Implies(link, self._same(self.star_s, self.states[k])))
            self.links.append(link)

    def _base_range(self, lo: int, hi: int) -> bool:
        """Is there a counterexample whose last step is at a depth in lo..hi?"""
        m = self.mgr
        self._last = (lo, hi)
        if lo == hi:
            return self._solve(self.base, [self.links[lo]], "base")
        sel = m.FreshSymbol(template=f"range{self.tag}_{lo}_{hi}_%d")
        self._scoped(m.Implies(sel, m.Or(self.links[lo:hi + 1])))
        return self._solve(self.base, [sel], "base")

    def _step_due(self, k: int, diameter: Optional[int]) -> bool:
        """Interleave: k = 0 always; later step cases while they cost at most a share of the base case."""
        if k == 0:
            return True
        if diameter is not None:  # the threshold closes anyway: k > 0 would only cost time
            return False
        spent = self.stats.get("step_seconds", 0.0) + self.stats.get("step_encode_seconds", 0.0)
        return k < 3 or spent <= self.stats.get("base_seconds", 0.0)

    def _step_closes(self, k: int) -> bool:
        """The step case at k is UNSAT: no simple path of k + 1 states, good before the last, bad at it."""
        if k == 0:
            # D(u) & Bad(u, i): exactly the base solver's bad copy without a link (its path
            # part is satisfiable: every state before a counterexample has a successor)
            return not self._solve(self.base, [], "step")
        if self.step is None:
            self.step = self._solver()
        while len(self.us) <= k:
            self._extend_step()
        return not self._solve(self.step, [self.uflags[k]], "step")

    def _extend_step(self) -> None:
        """Add u_j (j = len(us)): transition from u_{j-1}, property at u_{j-1}, distinct from all."""
        t = time.perf_counter()
        m = self.mgr
        us, ui = self.us, self.ui
        j = len(us)
        u = self.tr.frame(f"u{j}", self.svars)
        i = self.tr.frame(f"ui{j}", self.ivars)
        fs = self.tr.domain(u) + self.tr.domain(i)
        if j > 0:
            fs += self._trans(us[j - 1], ui[j - 1], u)
            fs += [m.Not(self._same(u, prev)) for prev in us]
            fs.append(m.Not(self.ubad[j - 1]))  # the property holds at u_{j-1} (under its own input)
        bad = self._bad(u, i)[0]
        flag = m.FreshSymbol(template=f"stepbad{j}_%d")
        fs.append(m.Implies(flag, bad))
        for f in fs:
            self.step.add_assertion(f)
        us.append(u)
        ui.append(i)
        self.ubad.append(bad)
        self.uflags.append(flag)
        self.stats["step_encode_seconds"] = self.stats.get("step_encode_seconds", 0.0) + time.perf_counter() - t

    # ------------------------------------------------------------ results

    def _value(self, solver: Any, sym: Any, name: str) -> int:
        v = self._reader.get_value(sym)
        if v.is_bool_constant():
            return int(bool(v.constant_value()))
        x = int(v.constant_value())
        w = self.tr.width
        return x - (1 << w) if x >= (1 << (w - 1)) else x

    def _counterexample(self, k: int) -> CheckResult:
        solver, states, inputs, star_i = self.base, self.states, self.inputs, self.star_i
        # z3's per-value get_value rebuilds the model each time: read from one model instead
        self._reader = solver.get_model() if self.b.opts["solver"] == "z3" else solver
        steps = []
        for t in range(k + 1):
            row = {v: self._value(solver, states[t][v], v) for v in self.svars}
            src = inputs[t] if t < k else star_i
            row.update({n: self._value(solver, src[n], n) for n in self.ivars})
            steps.append(row)
        violated = [n for n, p in self.bad_parts if self._value(solver, p, n)]
        inv = next((n for n in violated if not n.startswith("!range:")), None)
        if inv is None:
            var = violated[0].split(":", 1)[1]
            raise ValueError(f"model {self.model.name}: next value of {var} leaves its range "
                             f"(at step {k})")
        trace = Trace(steps, inv)
        cut = replay(self.model, trace)
        if cut.length != trace.length:
            raise BackendError(f"bmc: counterexample of length {trace.length} already violates "
                               f"{inv} at step {cut.length - 1} (not shortest: a translation bug)")
        self.stats["depth"] = k
        return CheckResult(Verdict.UNSAFE, "bmc", trace=trace, seconds=time.perf_counter() - self.t0,
                           stats=dict(self.stats))

    def _safe(self, proof: Proof, k: int) -> CheckResult:
        self.stats["k"] = k
        self.stats["depth"] = k
        return CheckResult(Verdict.SAFE, "bmc", proof=proof, seconds=time.perf_counter() - self.t0,
                           stats=dict(self.stats))

    def _unknown(self, reason: str, depth: int) -> CheckResult:
        self.stats["depth"] = depth
        return CheckResult(Verdict.UNKNOWN, "bmc", reason=reason, seconds=time.perf_counter() - self.t0,
                           stats=dict(self.stats))


@hookimpl
def register_backends(register):
    register(BmcBackend)
