"""Bounded model checking with real proofs, over pySMT bit-vectors (any installed solver).

The backend class, its options and the state it keeps across the checks of one run:

* ``bmc_translate``: IR -> pySMT bit-vector terms, of one width that makes them exact;
* ``bmc_engine``: one check, the BMC base cases, k-induction step cases and the threshold
  stop, over a :class:`~.bmc_engine.Path` (the base solver and its unrolled path);
* here: solver selection, the reachability diameter behind the completeness threshold
  (explored by ``core.explore``), and the caches. The refinement loop keeps one backend object
  for a run and changes only the environment between checks, so the backend keeps the last
  path and the diameters of the transition parts it has seen; nothing is module-global.

See docs/bmc.md for the soundness arguments. A run that stops at ``max_depth``
or on the timeout is UNKNOWN with the depth reached; never SAFE.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import pysmt
from pysmt.environment import Environment, pop_env, push_env

from voxcegar.core.backend import Backend
from voxcegar.core.explore import (Exploration, InputGrid, StateSpace, combined_size, next_inputs, state_count,
                                   transition_key)
from voxcegar.core.hookspecs import hookimpl
from voxcegar.core.model import Model
from voxcegar.core.result import CheckResult, ProgressFn

from .bmc_engine import Engine, Path
from .bmc_translate import Translator, model_width

__all__ = ["BmcBackend", "Translator", "installed_solvers", "model_width", "reachability_diameter"]

#: diameters kept per backend object (one per transition part seen)
_DIAMETERS_KEPT = 16


def installed_solvers() -> dict[str, str]:
    """name -> version for every pySMT solver usable here."""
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


def reachability_diameter(model: Model, state_limit: int, input_limit: int = 4096,
                          deadline: float | None = None) -> int | None:
    """The largest BFS distance from the initial states of any reachable state, or None.

    Exact: the states are explored with the reference evaluator, every next-option and
    every value of the inputs that ``next`` reads. Transitions whose value leaves a
    variable's range are dropped (the SMT encoding drops them too; such steps are
    reported separately as a model error). None when the state space or the inputs
    are over the limits, or the deadline passes.
    """
    if state_count(model) > state_limit:
        return None
    names = next_inputs(model)
    if combined_size(model.inputs, names) > input_limit:
        return None
    reach = Exploration(model, StateSpace(model), InputGrid(model, names), drop_escapes=True, parents=False)
    while True:
        if deadline is not None and time.perf_counter() > deadline:
            return None
        if not reach.extend():
            return reach.depth


class BmcBackend(Backend):
    name = "bmc"
    description = ("pySMT bit-vector BMC with k-induction (simple paths) and a completeness "
                   "threshold; shortest counterexamples, any installed SMT solver")
    capabilities = frozenset({"proof", "shortest", "inputs", "choice"})
    preferred_encoding = "touched"
    options = {
        "solver": (str, "z3", "pySMT solver name (z3, cvc5, msat, ... whichever is installed)"),
        "max_depth": (int, 100_000, "stop with UNKNOWN after checking this depth"),
        "induction": (bool, True, "run k-induction step checks (with the simple-path constraint)"),
        "threshold": (bool, True, "prove by a completeness threshold when the state space is small"),
        "threshold_states": (int, 1_000_000, "explore the state graph for the threshold up to this many states"),
        "search": (("linear", "doubling"), "doubling", "depth order: linear (0, 1, 2, ...) or doubling (1, 3, 7, ... then bisect)"),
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
        self._path: Path | None = None  # the last check's base solver and path
        self._diameters: dict[Any, int | None] = {}
        self._lock = threading.Lock()  # one check at a time on the kept path

    @classmethod
    def availability(cls) -> tuple[bool, str]:
        solvers = installed_solvers()
        if not solvers:
            return False, f"pySMT {pysmt.__version__} finds no SMT solver (pip install z3-solver)"
        have = ", ".join(f"{n} {v}" for n, v in solvers.items())
        return True, f"pySMT {pysmt.__version__}; solvers: {have}"

    # ------------------------------------------------------------ check

    def check(self, model: Model, *, timeout: float | None = None,
              progress: ProgressFn | None = None) -> CheckResult:
        model = model.validate().cone()   # observables (an entry's voxel) need no terms
        width, bounds = model_width(model)
        key = (transition_key(model, next_inputs(model)), self.opts["solver"])
        with self._lock:
            path = self._path
            # a wider path than this model needs is still exact (no subexpression overflows)
            if path is None or path.key != key or path.width < width:
                last = None if path is None else path.last_depth
                path = self._path = Path(key, Environment(), width + 2)  # room for later checks
                path.last_depth = last  # only a guess (the order of the queries): kept across transition parts
            path.checks += 1
            # pySMT 0.9.6 reads the global environment inside its own calls (FNode.get_type,
            # substitute and simplify, Solver.add_assertion, get_value): terms and solvers are
            # built in this path's own environment, made current only for the check
            push_env(path.env)
            try:
                return Engine(self, model, path, bounds, timeout, progress).run()
            finally:
                pop_env()

    def diameter(self, model: Model, deadline: float | None) -> int | None:
        """:func:`reachability_diameter`, remembered for models with the same transition part.

        The refinement loop changes only the environment between checks, never the
        behaviour, so the state graph is explored once per scenario. A search cut by the
        deadline is not remembered.
        """
        key = (transition_key(model, next_inputs(model)), self.opts["threshold_states"])
        if key in self._diameters:
            return self._diameters[key]
        d = reachability_diameter(model, self.opts["threshold_states"], deadline=deadline)
        if d is not None or deadline is None or time.perf_counter() < deadline:
            if len(self._diameters) >= _DIAMETERS_KEPT:
                self._diameters.pop(next(iter(self._diameters)))
            self._diameters[key] = d
        return d


@hookimpl
def register_backends(register):
    register(BmcBackend)
