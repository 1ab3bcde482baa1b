"""The bmc engines for one check: BMC base cases, k-induction step cases, the threshold's stop.

Interleaved per depth k = 0, 1, 2, ... (docs/bmc.md, "Engines", for the soundness arguments):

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
  the invariants.
* **Completeness threshold.** With the reachability diameter D (the backend
  computes it by explicit exploration, ``core.explore``), no counterexample at
  depths 0..D proves the invariants.

The 0-step case is asked on the base solver itself (the bad copy without a link). When a
threshold is known, later step cases are skipped. The base solver and its path live in a
:class:`Path` that the backend keeps for the next check with the same transition part (the
refinement loop changes only the environment): each check's bad copy, links and range
selectors live in their own push/pop scope on top of it, popped when the check ends.
"""

from __future__ import annotations

import time
from typing import Any

from pysmt.exceptions import SolverReturnedUnknownResultError

from voxcegar.core.errors import ModelError
from voxcegar.core.explore import initial_values, next_inputs
from voxcegar.core.model import BoolType, Bounds, Model, evaluate
from voxcegar.core.result import BackendError, CheckResult, ProgressFn, Proof, Trace, Verdict, replay

from .bmc_translate import Translator


#: steps unrolled past the depth a query needs (at least; an eighth of it on long paths)
_AHEAD = 64
#: with z3, the path's steps are substituted into a z3 template and models are read through z3's own API; off,
#: z3 takes the route of every other solver (the tests check both)
Z3_DIRECT = True


class _Stop(Exception):
    """Internal: the time budget ran out."""


class Path:
    """The base solver and its unrolled path s_0..s_k (init, transitions, domains), in ``env``.

    Asserted once and kept by the backend for the next check with the same ``key`` (transition
    part and solver); each check works in a push/pop scope above it (:class:`Engine`).
    """

    def __init__(self, key: Any, env: Any, width: int) -> None:
        self.key = key
        self.env = env
        self.width = width
        self.solver: Any = None
        self.states: list[dict[str, Any]] = []
        self.inputs: list[dict[str, Any]] = []
        # link literals l_k -> S* = s_k to the bad copy's state S* (the same symbols in every check): asserted
        # with the path, once, not again in every check (10^5 of them on a long cycle)
        self.links: list[Any] = []
        self.checks = 0
        # the depth of the last counterexample on this path: the next check asks there first (refinement
        # mostly moves the first hit no earlier), a guess that orders the queries and proves nothing
        self.last_depth: int | None = None
        # z3 only: one step of the path as a z3 term over template symbols, and those symbols (Engine._z3_step)
        self.template: Any = None
        self.z3_symbols: dict[Any, Any] = {}  # z3 only: pySMT symbol -> its z3 term, for reading models


class Engine:
    """One check: the base solver (kept in ``path`` across checks) and the step solver, and their unrollings."""

    def __init__(self, backend: Any, model: Model, path: Path, bounds: Bounds,
                 timeout: float | None, progress: ProgressFn | None) -> None:
        self.b = backend
        self.model = model
        self.path = path
        self.env = path.env
        self.mgr = path.env.formula_manager
        self.width, self.bounds = path.width, bounds
        self.tag = path.checks
        self.progress = progress
        self.t0 = time.perf_counter()
        self.deadline = None if timeout is None else self.t0 + timeout
        self.timeout = timeout
        self.svars = list(model.state)
        self.ivars = list(model.inputs)
        # the path's steps carry only the inputs the transitions read: the others (a probe, a list entry)
        # matter only at the bad copy, and leaving them out keeps the path for checks whose domains differ
        self.path_ivars = next_inputs(model)
        self.stats: dict[str, Any] = {"solver": f"{backend.opts['solver']} {backend.solver_version}",
                                      "solver_calls": 0, "solver_seconds": 0.0,
                                      "base_calls": 0, "step_calls": 0, "width": self.width}
        self.tr = Translator(model, self.mgr, self.width, bounds)
        self.diameter: int | None = None
        # base solver: the path s_0..s_k (kept in ``path``), and in a pushed scope this check's
        # bad copy (S*, I*), its link literals l_k -> S* = s_k and range selectors (``scoped``)
        self.base: Any = None
        self.star_s = self.tr.frame("bs", self.svars)
        self.star_i = self.tr.frame(f"bi{self.tag}", self.ivars)
        self.bad_parts: list[tuple[str, Any]] = []
        self.scoped: list[Any] = []
        self.pushed = False
        self.last_range: tuple[int, int] | None = None  # the depths of the last base query
        self.last_sat = False  # and its answer
        # step solver: the simple path u_0..u_k, its inputs, "bad at u_j" flags and terms
        self.step: Any = None
        self.us: list[dict[str, Any]] = []
        self.ui: list[dict[str, Any]] = []
        self.uflags: list[Any] = []
        self.ubad: list[Any] = []
        self.zmodel: Any = None  # z3's model of the last counterexample, when the solver is z3

    # ------------------------------------------------------------ solver plumbing

    def _solver(self) -> Any:
        return self.env.factory.Solver(name=self.b.opts["solver"], logic="QF_BV")

    def _solve(self, solver: Any, assumptions: list[Any], kind: str) -> bool:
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
            for o in self.model.next[v]:
                if self._may_escape(v, o):
                    x = self.tr.as_int(self.tr.term(o, env, memo))
                    parts.append((f"!range:{v}", self.tr.outside(x, *self.model.state[v].span())))
        return m.Or([p for _, p in parts]), parts

    def _may_escape(self, v: str, o: Any) -> bool:
        """Can the next option ``o`` of the integer variable ``v`` leave its range (by its bounds)?"""
        t = self.model.state[v]
        if isinstance(t, BoolType):
            return False
        lo, hi = t.span()
        blo, bhi = self.bounds(o)
        return blo < lo or bhi > hi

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
                if self._may_escape(v, o):
                    escapes.append(self.tr.outside(x, *t.span()))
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
        model = self.model
        te = time.perf_counter()
        initial_values(model)  # ValueError if an initial value is out of range
        if self.b.opts["threshold"]:
            td = time.perf_counter()
            self.diameter = self.b.diameter(model, self.deadline)
            self.stats["threshold_seconds"] = time.perf_counter() - td
            self.stats["threshold"] = self.diameter

        path = self.path
        self.stats["path_reused"] = path.solver is not None
        self.stats["path_steps_reused"] = max(0, len(path.states) - 1)
        if path.solver is None:
            path.solver = self._solver()
            path.states.append(self.tr.frame("s0", self.svars))
            for f in self._init(path.states[0]) + self.tr.domain(path.states[0]):
                path.solver.add_assertion(f)
            path.solver.add_assertion(self._link(0))
        self.base = path.solver
        bad, self.bad_parts = self._bad(self.star_s, self.star_i)
        self.base.push()
        self.pushed = True
        for f in self.tr.domain(self.star_s) + self.tr.domain(self.star_i) + [bad]:
            self._scoped(f)
        self.stats["encode_seconds"] = time.perf_counter() - te
        try:
            return self._loop(self.diameter)
        finally:
            if self.pushed:
                self.base.pop()  # drop this check's copy; the path stays for the next check

    def _scoped(self, f: Any) -> None:
        self.base.add_assertion(f)
        self.scoped.append(f)

    def _loop(self, diameter: int | None) -> CheckResult:
        max_depth = self.b.opts["max_depth"]
        doubling = self.b.opts["search"] == "doubling"
        cap = max_depth if diameter is None else min(max_depth, diameter)
        checked = -1      # no counterexample of depth <= checked
        next_step = 0     # next k for the induction step case
        # doubling: the depths below the last check's counterexample first (one query, usually UNSAT), then
        # galloping up from there (widths 1, 2, 4, ...: the next hit is mostly a few steps deeper, and a
        # query's cost grows with the path it needs); with no last depth that is the plain doubling 0, 1..2,
        # 3..6, ... Every depth below the answer is refuted either way, so the counterexample is a shortest one
        guess = self.path.last_depth if doubling else None
        width = 1
        try:
            while True:
                first = guess is not None and checked < 0 and guess >= 1
                if first:
                    hi = guess - 1  # type: ignore[operator]  # guess is not None here
                elif doubling:
                    hi = checked + width
                else:
                    hi = checked + 1
                hi = max(min(hi, cap), checked + 1)
                self._unroll(hi)
                if self._base_range(checked + 1, hi):
                    return self._counterexample(self._least(checked + 1, hi, down=first))
                checked = hi
                if doubling and not first:
                    width *= 2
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

    def _least(self, lo: int, hi: int, *, down: bool) -> int:
        """The least depth in lo..hi with a counterexample (there is one; none below lo), the solver's model
        at that depth. ``down``: the hit is expected near ``hi`` (below the last check's), so first gallop
        down from it (lo..hi-1, lo..hi-3, lo..hi-7, ...), then bisect."""
        step = 1
        while down and hi - step >= lo:
            if not self._base_range(lo, hi - step):
                lo = hi - step + 1
                self.stats["depth"] = lo - 1
                break
            hi -= step
            step *= 2
        while lo < hi:
            mid = (lo + hi) // 2
            if self._base_range(lo, mid):
                hi = mid
            else:
                lo = mid + 1
                self.stats["depth"] = mid
        if self.last_range != (hi, hi) or not self.last_sat:
            if not self._base_range(hi, hi):
                raise BackendError("bmc: solver answers are inconsistent")
        return hi

    def _unroll(self, depth: int) -> None:
        """Extend the base path to s_0..s_depth (with a link literal per state)."""
        if len(self.path.states) <= depth:
            # the path lives below this check's scope: pop, extend (in chunks, for the next
            # checks too), push and restore the scope
            cap = self.b.opts["max_depth"] if self.diameter is None else min(self.diameter, self.b.opts["max_depth"])
            # a little beyond the depth asked (each extension pops and re-pushes this check's scope, tens of ms
            # on z3), but not far: every query, SAT ones most, costs more with every step on the path
            target = max(depth, min(cap, depth + max(_AHEAD, depth // 8)))
            self.base.pop()
            self.pushed = False
            template = self._z3_step() if self._z3_direct() else None
            while len(self.path.states) <= target:
                k = len(self.path.states) - 1
                i_k = self.tr.frame(f"i{k}", self.path_ivars)
                s_n = self.tr.frame(f"s{k + 1}", self.svars)
                if template is None:
                    for f in self._trans(self.path.states[k], i_k, s_n) + self.tr.domain(i_k) + self.tr.domain(s_n):
                        self.base.add_assertion(f)
                else:
                    self._z3_add_step(template, self.path.states[k], i_k, s_n)
                self.path.inputs.append(i_k)
                self.path.states.append(s_n)
                if template is None:
                    self.base.add_assertion(self._link(k + 1))
            self.base.push()
            self.pushed = True
            for f in self.scoped:
                self.base.add_assertion(f)

    def _z3_direct(self) -> bool:
        return Z3_DIRECT and self.b.opts["solver"] == "z3"

    def _z3_step(self) -> Any:
        """z3 only: one step of the path (transition, domains of its input and target, the target's link) as a
        z3 term over template symbols, built once per path; each step substitutes its own symbols in z3.

        The same formulas as the generic route (``_trans``, ``domain``, ``_link``), translated once instead of
        once per step (the translation and pySMT's conversion were about 2 ms a step, the substitution is
        tens of microseconds)."""
        if self.path.template is None:
            import z3
            conv = self.base.converter.convert
            s, i, n = (self.tr.frame(t, names) for t, names in
                       (("tmpl_s", self.svars), ("tmpl_i", self.path_ivars), ("tmpl_n", self.svars)))
            link = self.mgr.Symbol("tmpl_link")
            fs = self._trans(s, i, n) + self.tr.domain(i) + self.tr.domain(n)
            fs.append(self.mgr.Implies(link, self._same(self.star_s, n)))
            body = z3.And([conv(f) for f in fs])
            holes = [conv(x) for x in [*s.values(), *i.values(), *n.values(), link]]
            self.path.template = (body, holes)
        return self.path.template

    def _z3_add_step(self, template: Any, s: dict[str, Any], i: dict[str, Any], n: dict[str, Any]) -> None:
        """The step s -(i)-> n and the link of n, by substitution into the z3 template, straight to z3."""
        import z3
        body, holes = template
        conv = self.base.converter.convert
        link = self.mgr.Symbol(f"link_{len(self.path.links)}")
        self.path.links.append(link)
        syms = [*(s[v] for v in self.svars), *(i[v] for v in self.path_ivars), *(n[v] for v in self.svars), link]
        if self.base.pending_pop:  # pySMT's lazy pop (never pending here: the assumptions are literals)
            self.base.pop()
        self.base.z3.add(z3.substitute(body, *zip(holes, (conv(x) for x in syms), strict=True)))

    def _link(self, k: int) -> Any:
        """The implication l_k -> S* = s_k (l_k appended to the path's links)."""
        link = self.mgr.Symbol(f"link_{k}")
        self.path.links.append(link)
        return self.mgr.Implies(link, self._same(self.star_s, self.path.states[k]))

    @property
    def links(self) -> list[Any]:
        return self.path.links

    def _base_range(self, lo: int, hi: int) -> bool:
        """Is there a counterexample whose last step is at a depth in lo..hi?"""
        m = self.mgr
        self.last_range = (lo, hi)
        if lo == hi:
            self.last_sat = self._solve(self.base, [self.links[lo]], "base")
        else:
            sel = m.FreshSymbol(template=f"range{self.tag}_{lo}_{hi}_%d")
            self._scoped(m.Implies(sel, m.Or(self.links[lo:hi + 1])))
            self.last_sat = self._solve(self.base, [sel], "base")
        return self.last_sat

    def _step_due(self, k: int, diameter: int | None) -> bool:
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

    def _value(self, sym: Any) -> int:
        """The value of ``sym`` in the last model: booleans as 0/1, bit-vectors as signed."""
        w = self.tr.width
        if self.zmodel is not None:
            # z3's own model, not pySMT's: pySMT converts every value back into a formula (a quarter of
            # a check's time on a 500-step counterexample)
            import z3
            t = self.path.z3_symbols.get(sym)
            if t is None:  # pySMT's conversion walks the term each time (most of the reading): symbols once
                t = self.base.converter.convert(sym)
                if sym.is_symbol():
                    self.path.z3_symbols[sym] = t
            z = self.zmodel.eval(t, model_completion=True)
            if z3.is_bool(z):
                return int(z3.is_true(z))
            x = z.as_long()
            return x - (1 << w) if x >= (1 << (w - 1)) else x
        v = self.base.get_value(sym)
        if v.is_bool_constant():
            return int(bool(v.constant_value()))
        x = int(v.constant_value())
        return x - (1 << w) if x >= (1 << (w - 1)) else x

    def _counterexample(self, k: int) -> CheckResult:
        states, inputs, star_i = self.path.states, self.path.inputs, self.star_i
        # z3's per-value get_value rebuilds the model each time: read from one model instead
        self.zmodel = self.base.z3.model() if self._z3_direct() else None
        steps = []
        for t in range(k + 1):
            row = {v: self._value(states[t][v]) for v in self.svars}
            src = inputs[t] if t < k else star_i
            # an input the transitions do not read is free before the last step: its lowest value
            row.update({n: self._value(src[n]) if n in src else self.model.inputs[n].span()[0]
                        for n in self.ivars})
            steps.append(row)
        violated = [n for n, p in self.bad_parts if self._value(p)]
        inv = next((n for n in violated if not n.startswith("!range:")), None)
        if inv is None:
            var = violated[0].split(":", 1)[1]
            raise ModelError(f"model {self.model.name}: next value of {var} leaves its range "
                             f"(at step {k})")
        trace = Trace(steps, inv)
        cut = replay(self.model, trace)
        if cut.length != trace.length:
            raise BackendError(f"bmc: counterexample of length {trace.length} already violates "
                               f"{inv} at step {cut.length - 1} (not shortest: a translation bug)")
        self.stats["depth"] = k
        self.path.last_depth = k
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
