"""Explicit-state backend: breadth-first search over the reachable states, in numpy.

Every reachable state is visited with every input value the invariants read, so
a SAFE verdict is a complete proof, and because the search goes layer by layer
the first violation found is at the least depth: counterexamples are shortest.
Ties at that depth go to the smallest state (then input) in mixed-radix order,
so the answer is deterministic.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from voxcegar.core.backend import Backend, ModelNotSupported
from voxcegar.core.explore import (Exploration, InputGrid, StateSpace, combined_size, next_inputs, state_count,
                                   transition_key)
from voxcegar.core.hookspecs import hookimpl
from voxcegar.core.model import Bounds, Model, evaluate, reads
from voxcegar.core.result import CheckResult, ProgressFn, Proof, Trace, Verdict

# elements evaluated at once: bounds memory of the broadcast (states x inputs) arrays
_CHUNK = 1 << 20


def _check_int64(model: Model) -> None:
    """Refuse a model some subexpression of which could overflow numpy's int64."""
    limit = 1 << 62
    for lo, hi in Bounds(model).all_spans():
        if lo < -limit or hi > limit:
            raise ModelNotSupported(f"explicit: a value in {lo}..{hi} does not fit "
                                    "its 64-bit arithmetic")


def _batch_end(reach: Exploration, checked: int, width: int) -> int:
    """The end of the next batch of layers from ``checked`` when every layer is known (as the layered loop
    would cut it: the first layer at which states x invariant inputs reach _CHUNK, included)."""
    while reach.extend():
        pass
    sizes = reach.layer_sizes()
    if checked >= len(sizes):
        return checked
    cum = np.cumsum(sizes[checked:]) * width
    return min(len(sizes), checked + int(np.searchsorted(cum, _CHUNK)) + 1)


class ExplicitBackend(Backend):
    name = "explicit"
    description = "breadth-first explicit-state search in numpy (complete, shortest counterexamples)"
    capabilities = frozenset({"proof", "shortest", "inputs", "choice"})
    preferred_encoding = "touched"
    options = {
        "state_limit": (int, 5_000_000, "stop with UNKNOWN after this many reachable states"),
        "input_limit": (int, 5_000_000, "refuse models whose inputs have more combined values"),
    }

    def __init__(self, **opts: Any) -> None:
        super().__init__(**opts)
        self._cache: dict[Any, Exploration] = {}

    def check(self, model: Model, *, timeout: float | None = None,
              progress: ProgressFn | None = None) -> CheckResult:
        t0 = time.perf_counter()
        model.validate()
        _check_int64(model)
        total = state_count(model)
        if total >= 1 << 62:
            raise ModelNotSupported(f"explicit: a state space of {total} values does not "
                                    "fit its 64-bit state keys")
        nxt_inputs = next_inputs(model)
        inv_inputs = sorted(reads(model, list(model.invariants.values()))[0] & set(model.inputs))
        for names in (nxt_inputs, inv_inputs):
            n = combined_size(model.inputs, names)
            if n > self.opts["input_limit"]:
                return self._unknown(f"inputs {', '.join(names)} have {n} combined values, over input_limit", t0, 0)
        inv_grid = InputGrid(model, inv_inputs)

        # the refinement loop changes only the environment between checks, so the reachable
        # states of the same init/next (and the defines they read) are kept and reused: an
        # exact cache keyed by those expressions, not a guess
        key = transition_key(model, nxt_inputs)
        reach = self._cache.get(key)
        reused = reach is not None
        if reach is None:
            reach = Exploration(model, StateSpace(model), InputGrid(model, nxt_inputs))
            self._cache = {key: reach}  # keep one behaviour: the loop never changes it
        reach.model = model  # next reads only the cached defines, identical in this model
        decode = reach.space.decode

        checked = 0  # layers checked so far
        while True:
            # gather layers until a batch is large enough (or the exploration ends)
            batch_n = 0
            end = checked
            if reach.whole:  # every layer is known: the batch ends where the layers' sizes add up
                end = _batch_end(reach, checked, inv_grid.size)
                if reach.explored > self.opts["state_limit"]:
                    return self._unknown(f"state limit {self.opts['state_limit']} reached at depth {end}",
                                         t0, reach.explored)
                if timeout is not None and time.perf_counter() - t0 > timeout:
                    return self._unknown(f"timeout after {timeout:g} s at depth {end}", t0, reach.explored)
            while batch_n < _CHUNK and not reach.whole:
                if end == len(reach.layers) and not reach.extend():
                    break
                batch_n += int(reach.layers[end].size) * inv_grid.size
                end += 1
                if reach.explored > self.opts["state_limit"]:
                    return self._unknown(f"state limit {self.opts['state_limit']} reached at depth {end}",
                                         t0, reach.explored)
                if timeout is not None and time.perf_counter() - t0 > timeout:
                    return self._unknown(f"timeout after {timeout:g} s at depth {end}", t0, reach.explored)
                if progress is not None and end % 64 == 0:
                    progress({"states": reach.explored, "depth": end})
            if end == checked:
                return CheckResult(Verdict.SAFE, self.name, proof=Proof.COMPLETE,
                                   seconds=time.perf_counter() - t0,
                                   stats={"states": reach.explored, "depth": len(reach.layers) - 1,
                                          "reused_exploration": reused})
            if reach.whole:
                keys, layer_of = reach.flat(checked, end)
            else:
                part = reach.layers[checked:end]
                keys = np.concatenate(part)
                layer_of = np.repeat(np.arange(checked, end), [len(p) for p in part])
            hit = self._violations(model, keys, layer_of, decode, inv_grid)
            if hit is not None:
                return self._trace(model, hit, reach, inv_grid, t0, reused)
            checked = end

    # ------------------------------------------------------------ helpers

    def _unknown(self, reason: str, t0: float, explored: int) -> CheckResult:
        return CheckResult(Verdict.UNKNOWN, self.name, reason=reason,
                           seconds=time.perf_counter() - t0, stats={"states": explored})

    def _violations(self, model: Model, keys: np.ndarray, layer_of: np.ndarray, decode: Any,
                    grid: InputGrid) -> tuple[int, int, int] | None:
        """(layer, state key, input index) of the least (layer, key, input) violation, or None."""
        order = np.lexsort((keys, layer_of))
        keys, layer_of = keys[order], layer_of[order]
        rows = max(1, _CHUNK // grid.size)
        for s in range(0, keys.size, rows):
            part = keys[s:s + rows]
            env: dict[str, Any] = {v: c[:, None] for v, c in decode(part).items()}
            env.update({n: c[None, :] for n, c in grid.cols.items()})
            bad = np.zeros((part.size, grid.size), dtype=bool)
            cache: dict[str, Any] = {}
            for inv in model.invariants.values():
                bad |= ~np.broadcast_to(evaluate(inv, env, model, cache), bad.shape)
            if bad.any():
                r, c = np.unravel_index(int(np.argmax(bad.ravel())), bad.shape)
                return int(layer_of[s + r]), int(part[r]), int(c)
        return None

    def _trace(self, model: Model, found: tuple[int, int, int], reach: Exploration, inv_grid: InputGrid,
               t0: float, reused: bool) -> CheckResult:
        parent, decode, nxt_grid, explored = reach.parent, reach.space.decode, reach.grid, reach.explored
        assert parent is not None
        depth, key, inv_idx = found
        chain = [(key, None)]
        while chain[-1][0] in parent:
            p, i = parent[chain[-1][0]]
            chain.append((p, i))
        # after reversing, chain[j] = (state j, index of the next-input that leads from it to state j + 1)
        chain.reverse()
        states = np.array([k for k, _ in chain], dtype=np.int64)
        via = np.array([i for _, i in chain[:-1]], dtype=np.int64)
        # the whole run as columns, decoded at once (a long motion's trace has a step per pose)
        cols = dict(decode(states))
        for n in model.inputs:
            cols[n] = np.full(len(states), model.inputs[n].span()[0], dtype=np.int64)
        for n in nxt_grid.names:
            cols[n][:-1] = nxt_grid.cols[n][via]
        for n in inv_grid.names:
            cols[n][-1] = inv_grid.cols[n][inv_idx]
        env = {n: np.int64(c[-1]) for n, c in cols.items()}
        violated = next(n for n, e in model.invariants.items() if not bool(evaluate(e, env, model)))
        assert len(states) == depth + 1
        return CheckResult(Verdict.UNSAFE, self.name, trace=Trace(columns=cols, invariant=violated),
                           seconds=time.perf_counter() - t0,
                           stats={"states": explored, "depth": depth, "reused_exploration": reused})


@hookimpl
def register_backends(register):
    register(ExplicitBackend)
