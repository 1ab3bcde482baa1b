"""Explicit-state backend: breadth-first search over the reachable states, in numpy.

Every reachable state is visited with every input value the invariants read, so
a SAFE verdict is a complete proof, and because the search goes layer by layer
the first violation found is at the least depth: counterexamples are shortest.
Ties at that depth go to the smallest state (then input) in mixed-radix order,
so the answer is deterministic.
"""

from __future__ import annotations

import itertools
import time
from typing import Any, Optional

import numpy as np

from voxcegar.core.backend import Backend, ModelNotSupported
from voxcegar.core.hookspecs import hookimpl
from voxcegar.core.model import Bounds, Model, evaluate, reads
from voxcegar.core.result import CheckResult, ProgressFn, Proof, Trace, Verdict

# elements evaluated at once: bounds memory of the broadcast (states x inputs) arrays
_CHUNK = 1 << 20


def _check_int64(model: Model) -> None:
    """Refuse a model some subexpression of which could overflow numpy's int64."""
    b = Bounds(model)
    for e in (list(model.defines.values()) + list(model.invariants.values())
              + [o for opts in list(model.init.values()) + list(model.next.values()) for o in opts]):
        b(e)
    limit = 1 << 62
    for lo, hi in list(b.memo.values()) + [t.span() for t in list(model.state.values())
                                           + list(model.inputs.values())]:
        if lo < -limit or hi > limit:
            raise ModelNotSupported(f"explicit: a value in {lo}..{hi} does not fit "
                                    "its 64-bit arithmetic")


def _domain(t: Any) -> np.ndarray:
    lo, hi = t.span()
    return np.arange(lo, hi + 1, dtype=np.int64)


class _InputGrid:
    """The Cartesian product of the given inputs' domains, as flat columns."""

    def __init__(self, model: Model, names: list[str]) -> None:
        self.names = names
        doms = [_domain(model.inputs[n]) for n in names]
        if names:
            mesh = np.meshgrid(*doms, indexing="ij")
            self.cols = {n: m.ravel() for n, m in zip(names, mesh)}
            self.size = int(mesh[0].size)
        else:
            self.cols, self.size = {}, 1


class _Reach:
    """Breadth-first exploration of one behaviour, extended on demand.

    The refinement loop changes only the environment between checks, so the
    reachable states of the same init/next (and the defines they read) are kept
    and reused: an exact cache keyed by those expressions, not a guess.
    """

    def __init__(self, model: Model, nxt_grid: _InputGrid, use_bitmap: bool, total: int,
                 encode: Any, decode: Any, init_keys: np.ndarray) -> None:
        self.model, self.grid, self.encode, self.decode = model, nxt_grid, encode, decode
        self.use_bitmap = use_bitmap
        self.visited_bits = np.zeros(total, dtype=bool) if use_bitmap else None
        self.visited_set: set[int] = set()
        self.parent: dict[int, tuple[int, int]] = {}  # key -> (parent key, next-input index)
        self.layers: list[np.ndarray] = [init_keys]
        self._mark(init_keys)
        self.explored = int(init_keys.size)
        self.complete = False

    def _mark(self, keys: np.ndarray) -> None:
        if self.use_bitmap:
            self.visited_bits[keys] = True
        else:
            self.visited_set.update(int(k) for k in keys)

    def extend(self) -> bool:
        """Add the next layer; False when the exploration is complete."""
        if self.complete:
            return False
        frontier = self.layers[-1]
        succ, par, inp = ExplicitBackend._successors(self.model, frontier, self.decode, self.encode, self.grid)
        if self.use_bitmap:
            new = ~self.visited_bits[succ]
        else:
            new = np.array([int(k) not in self.visited_set for k in succ], dtype=bool)
        succ, par, inp = succ[new], par[new], inp[new]
        succ, first = np.unique(succ, return_index=True)
        par, inp = par[first], inp[first]
        if succ.size == 0:
            self.complete = True
            return False
        self._mark(succ)
        for k, p, i in zip(succ.tolist(), par.tolist(), inp.tolist()):
            self.parent[k] = (p, i)
        self.explored += int(succ.size)
        self.layers.append(succ)
        return True


class ExplicitBackend(Backend):
    name = "explicit"
    description = "breadth-first explicit-state search in numpy (complete, shortest counterexamples)"
    capabilities = frozenset({"proof", "shortest", "inputs", "choice"})
    preferred_encoding = "table"
    options = {
        "state_limit": (int, 5_000_000, "stop with UNKNOWN after this many reachable states"),
        "input_limit": (int, 5_000_000, "refuse models whose inputs have more combined values"),
    }

    def __init__(self, **opts: Any) -> None:
        super().__init__(**opts)
        self._cache: dict[Any, _Reach] = {}

    def check(self, model: Model, *, timeout: Optional[float] = None,
              progress: Optional[ProgressFn] = None) -> CheckResult:
        t0 = time.perf_counter()
        model.validate()
        svars = list(model.state)
        _check_int64(model)
        spans = [model.state[v].span() for v in svars]  # not the domains: a range may be huge
        total = 1
        for a, b in spans:
            total *= b - a + 1
        if total >= 1 << 62:
            raise ModelNotSupported(f"explicit: a state space of {total} values does not "
                                    "fit its 64-bit state keys")
        lo = np.array([a for a, _ in spans], dtype=np.int64)
        radix = np.array([b - a + 1 for a, b in spans], dtype=np.int64)
        stride = np.ones(len(svars), dtype=np.int64)
        for i in range(len(svars) - 2, -1, -1):
            stride[i] = stride[i + 1] * radix[i + 1]

        def encode(cols: dict[str, np.ndarray]) -> np.ndarray:
            key = np.zeros(len(next(iter(cols.values()))), dtype=np.int64)
            for i, v in enumerate(svars):
                key += (cols[v] - lo[i]) * stride[i]
            return key

        def decode(keys: np.ndarray) -> dict[str, np.ndarray]:
            return {v: (keys // stride[i]) % radix[i] + lo[i] for i, v in enumerate(svars)}

        next_exprs = [e for o in model.next.values() for e in o]
        next_vars, next_defines = reads(model, next_exprs)
        next_inputs = sorted(next_vars & set(model.inputs))
        inv_inputs = sorted(reads(model, list(model.invariants.values()))[0] & set(model.inputs))
        for names in (next_inputs, inv_inputs):
            n = int(np.prod([model.inputs[x].size() for x in names] or [1]))
            if n > self.opts["input_limit"]:
                return self._unknown(f"inputs {', '.join(names)} have {n} combined values, over input_limit", t0, 0)
        nxt_grid = _InputGrid(model, next_inputs)
        inv_grid = _InputGrid(model, inv_inputs)

        key = (tuple(model.state.items()), tuple((n, model.inputs[n]) for n in next_inputs),
               tuple(model.init.items()), tuple(model.next.items()),
               tuple((d, model.defines[d]) for d in sorted(next_defines)))
        reach = self._cache.get(key)
        reused = reach is not None
        if reach is None:
            init_vals = [sorted({int(evaluate(o, {}, model)) for o in model.init[v]}) for v in svars]
            init_keys = np.unique(encode({v: np.array(c, dtype=np.int64) for v, c in
                                          zip(svars, zip(*itertools.product(*init_vals)))}))
            reach = _Reach(model, nxt_grid, total <= (1 << 28), total, encode, decode, init_keys)
            self._cache = {key: reach}  # keep one behaviour: the loop never changes it
        reach.model = model  # next reads only the cached defines, identical in this model

        checked = 0  # layers checked so far
        while True:
            # gather layers until a batch is large enough (or the exploration ends)
            batch_n = 0
            end = checked
            while batch_n < _CHUNK:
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
            part = reach.layers[checked:end]
            keys = np.concatenate(part)
            layer_of = np.repeat(np.arange(checked, end), [len(p) for p in part])
            hit = self._violations(model, keys, layer_of, decode, inv_grid)
            if hit is not None:
                return self._trace(model, hit, reach.parent, decode, nxt_grid, inv_grid, reach.explored, t0,
                                   reused)
            checked = end

    # ------------------------------------------------------------ helpers

    def _unknown(self, reason: str, t0: float, explored: int) -> CheckResult:
        return CheckResult(Verdict.UNKNOWN, self.name, reason=reason,
                           seconds=time.perf_counter() - t0, stats={"states": explored})

    def _violations(self, model: Model, keys: np.ndarray, layer_of: np.ndarray, decode: Any,
                    grid: _InputGrid) -> Optional[tuple[int, int, int]]:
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

    @staticmethod
    def _successors(model: Model, keys: np.ndarray, decode: Any, encode: Any,
                    grid: _InputGrid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All successor keys, with their parent key and next-input index."""
        env: dict[str, Any] = {v: c[:, None] for v, c in decode(keys).items()}
        env.update({n: c[None, :] for n, c in grid.cols.items()})
        shape = (keys.size, grid.size)
        cache: dict[str, Any] = {}
        per_var = []
        for v in model.state:
            opts = [np.broadcast_to(evaluate(o, env, model, cache), shape).astype(np.int64)
                    for o in model.next[v]]
            per_var.append(opts)
        succ, par, inp = [], [], []
        pk = np.broadcast_to(keys[:, None], shape).ravel()
        ik = np.broadcast_to(np.arange(grid.size)[None, :], shape).ravel()
        for combo in itertools.product(*per_var):
            cols = {v: c.ravel() for v, c in zip(model.state, combo)}
            for v, c in cols.items():
                lo, hi = model.state[v].span()
                if not ((c >= lo) & (c <= hi)).all():
                    raise ValueError(f"model {model.name}: next value of {v} leaves its range")
            succ.append(encode(cols))
            par.append(pk)
            inp.append(ik)
        return np.concatenate(succ), np.concatenate(par), np.concatenate(inp)

    def _trace(self, model: Model, found: tuple[int, int, int], parent: dict[int, tuple[int, int]],
               decode: Any, nxt_grid: _InputGrid, inv_grid: _InputGrid, explored: int,
               t0: float, reused: bool) -> CheckResult:
        depth, key, inv_idx = found
        chain = [(key, None)]
        while chain[-1][0] in parent:
            p, i = parent[chain[-1][0]]
            chain.append((p, i))
        # after reversing, chain[j] = (state j, index of the next-input that leads from it to state j + 1)
        chain.reverse()
        states = [k for k, _ in chain]
        via = [i for _, i in chain[:-1]]
        steps = []
        for j, k in enumerate(states):
            vals = {v: int(c[0]) for v, c in decode(np.array([k], dtype=np.int64)).items()}
            inputs = {n: model.inputs[n].span()[0] for n in model.inputs}
            if j < len(via):
                inputs.update({n: int(nxt_grid.cols[n][via[j]]) for n in nxt_grid.names})
            else:
                inputs.update({n: int(inv_grid.cols[n][inv_idx]) for n in inv_grid.names})
            vals.update(inputs)
            steps.append(vals)
        env = {n: np.int64(v) for n, v in steps[-1].items()}
        violated = next(n for n, e in model.invariants.items() if not bool(evaluate(e, env, model)))
        assert len(steps) == depth + 1
        return CheckResult(Verdict.UNSAFE, self.name, trace=Trace(steps, violated),
                           seconds=time.perf_counter() - t0,
                           stats={"states": explored, "depth": depth, "reused_exploration": reused})


@hookimpl
def register_backends(register):
    register(ExplicitBackend)
