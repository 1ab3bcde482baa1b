"""Explicit-state exploration of a model: mixed-radix state keys and a breadth-first search, in numpy.

One implementation for the backends that explore the state graph: ``explicit`` (the search
itself, with parents for the counterexample) and ``bmc`` (the reachability diameter behind its
completeness threshold). Only the reference evaluator of ``core.model`` is used, so what is
explored is the IR's own semantics.

A state is a key ``sum((s_v - lo_v) * stride_v)`` over the state variables in declaration
order (the last one varies fastest); keys order states the way the explicit backend's
deterministic tie-breaking promises.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from .errors import ModelError
from .model import Expr, Model, Var, children, evaluate, reads

# state spaces up to this size keep a visited bitmap; larger ones a set of keys
BITMAP_STATES = 1 << 28
# transitions (states x next-inputs x next-option combinations) up to this many are computed for every state
# at once and searched in C (scipy), instead of layer by layer: a long motion has one layer per pose
WHOLE_GRAPH_TRANSITIONS = 1 << 23
# ... searched in Python below this many (importing scipy costs 0.25 s)
WHOLE_GRAPH_SCIPY = 1 << 14
# ... and only while those transitions times the expression nodes their next values evaluate stay below this
# (element operations of the vectorised pass): a behaviour tree's guarded step choice is a case with a branch
# per step, over every state, reachable or not, so the one pass can cost far more than the layers would
WHOLE_GRAPH_WORK = 1 << 31


def domain_values(t: Any) -> np.ndarray:
    """Every value of the type ``t`` (bool 0..1, an integer range, enum positions), as int64."""
    lo, hi = t.span()
    return np.arange(lo, hi + 1, dtype=np.int64)


def combined_size(types: dict[str, Any], names: list[str]) -> int:
    """How many valuations the variables ``names`` of ``types`` have together (1 for none)."""
    n = 1
    for x in names:
        n *= types[x].size()
    return n


def state_count(model: Model) -> int:
    """The number of states of ``model`` (a Python int: it may be huge)."""
    n = 1
    for t in model.state.values():
        lo, hi = t.span()  # not the domain: a range may be huge
        n *= hi - lo + 1
    return n


def next_exprs(model: Model) -> list[Expr]:
    return [e for opts in model.next.values() for e in opts]


def next_inputs(model: Model) -> list[str]:
    """The inputs the transitions read (through defines), sorted."""
    return sorted(reads(model, next_exprs(model))[0] & set(model.inputs))


def transition_key(model: Model, inputs: list[str]) -> tuple:
    """Everything the state graph depends on: the state types, the types of ``inputs``, init, next
    and the defines next reads. Equal keys mean the same reachable states, whatever else differs
    (the refinement loop changes only the environment between checks)."""
    defines = reads(model, next_exprs(model))[1]
    return (tuple(model.state.items()), tuple((n, model.inputs[n]) for n in inputs),
            tuple(model.init.items()), tuple(model.next.items()),
            tuple((d, model.defines[d]) for d in sorted(defines)))


def initial_values(model: Model) -> list[list[int]]:
    """Per state variable (in order), the sorted values of its init options; ValueError if one is out of range."""
    out = []
    for v, t in model.state.items():
        lo, hi = t.span()
        vals = sorted({int(evaluate(o, {}, model)) for o in model.init[v]})
        if vals[0] < lo or vals[-1] > hi:
            raise ValueError(f"model {model.name}: initial value of {v} is outside {lo}..{hi}")
        out.append(vals)
    return out


class InputGrid:
    """The Cartesian product of the given inputs' domains, as flat columns (``size`` rows)."""

    def __init__(self, model: Model, names: list[str]) -> None:
        self.names = names
        if names:
            mesh = np.meshgrid(*[domain_values(model.inputs[n]) for n in names], indexing="ij")
            self.cols = {n: m.ravel() for n, m in zip(names, mesh, strict=True)}
            self.size = int(mesh[0].size)
        else:
            self.cols, self.size = {}, 1


class StateSpace:
    """Mixed-radix keys of the states of ``model``; build it only when :func:`state_count` fits int64."""

    def __init__(self, model: Model) -> None:
        self.names = list(model.state)
        spans = [model.state[v].span() for v in self.names]
        self.total = state_count(model)
        self.lo = np.array([a for a, _ in spans], dtype=np.int64)
        self.hi = np.array([b for _, b in spans], dtype=np.int64)
        self.radix = self.hi - self.lo + 1
        self.stride = np.ones(len(self.names), dtype=np.int64)
        for i in range(len(self.names) - 2, -1, -1):
            self.stride[i] = self.stride[i + 1] * self.radix[i + 1]

    def encode(self, cols: dict[str, np.ndarray], n: int) -> np.ndarray:
        """The keys of ``n`` states given as one column per state variable."""
        key = np.zeros(n, dtype=np.int64)
        for i, v in enumerate(self.names):
            key += (cols[v] - self.lo[i]) * self.stride[i]
        return key

    def decode(self, keys: np.ndarray) -> dict[str, np.ndarray]:
        return {v: (keys // self.stride[i]) % self.radix[i] + self.lo[i] for i, v in enumerate(self.names)}

    def initial_keys(self, model: Model) -> np.ndarray:
        """The sorted keys of the initial states (every combination of the init options)."""
        vals = initial_values(model)
        combos = zip(*itertools.product(*vals), strict=True)  # one column per variable (every option list is non-empty)
        cols = {v: np.array(c, dtype=np.int64) for v, c in zip(self.names, combos, strict=True)}
        return np.unique(self.encode(cols, int(np.prod([len(x) for x in vals]))))


def successors(model: Model, space: StateSpace, keys: np.ndarray, grid: InputGrid,
               drop_escapes: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(successor key, parent key, next-input index) of every transition from ``keys``.

    Every next-option of every variable and every row of ``grid`` (the inputs next reads).
    A value outside its variable's range is a ValueError, or with ``drop_escapes`` the
    transition is left out.
    """
    succ, par, inp, _, escapes = successors_ordered(model, space, keys, grid)
    if escapes and not drop_escapes:
        raise ModelError(f"model {model.name}: next value of {escapes[0][1]} leaves its range")
    return succ, par, inp


def successors_ordered(model: Model, space: StateSpace, keys: np.ndarray, grid: InputGrid
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[tuple[np.ndarray, str]]]:
    """(successor key, parent key, next-input index, option-combination index, escapes): the transitions from
    ``keys`` that stay in range, in successor order (combination, then parent as given, then input), and per
    (combination, variable) in that order where a next value leaves the variable's range, (the parent keys, the
    variable's name)."""
    env: dict[str, Any] = {v: c[:, None] for v, c in space.decode(keys).items()}
    env.update({n: c[None, :] for n, c in grid.cols.items()})
    shape = (keys.size, grid.size)
    cache: dict[str, Any] = {}
    per_var = [[np.broadcast_to(evaluate(o, env, model, cache), shape).astype(np.int64).ravel()
                for o in model.next[v]] for v in space.names]
    pk = np.broadcast_to(keys[:, None], shape).ravel()
    ik = np.broadcast_to(np.arange(grid.size)[None, :], shape).ravel()
    succ, par, inp, com = [], [], [], []
    esc: list[tuple[np.ndarray, str]] = []
    for j, combo in enumerate(itertools.product(*per_var)):
        ok = None
        for i, c in enumerate(combo):
            inside = (c >= space.lo[i]) & (c <= space.hi[i])
            if not inside.all():
                esc.append((pk[~inside], space.names[i]))
                ok = inside if ok is None else ok & inside
        cols = dict(zip(space.names, combo, strict=True))
        p, q = pk, ik
        if ok is not None:
            cols = {v: c[ok] for v, c in cols.items()}
            p, q = pk[ok], ik[ok]
        succ.append(space.encode(cols, p.size))
        par.append(p)
        inp.append(q)
        com.append(np.full(p.size, j, dtype=np.int64))
    return np.concatenate(succ), np.concatenate(par), np.concatenate(inp), np.concatenate(com), esc


def next_work(model: Model) -> int:
    """Expression nodes evaluated for the next values (the next options and the defines they read, each once):
    what one state's transitions cost the reference evaluator, per element."""
    seen: set[str] = set()
    stack: list[Expr] = [o for v in model.next for o in model.next[v]]
    count = 0
    while stack:
        x = stack.pop()
        count += 1
        if isinstance(x, Var) and x.name in model.defines and x.name not in seen:
            seen.add(x.name)
            stack.append(model.defines[x.name])
        stack.extend(children(x))
    return count


def _bfs_depths(n: int, par: np.ndarray, succ: np.ndarray, init: np.ndarray) -> np.ndarray:
    """(n,) float: the least number of transitions (par[i] -> succ[i]) from ``init`` to each state, inf where
    none leads (what scipy's unweighted dijkstra gives, for small graphs without importing it)."""
    order = np.argsort(par, kind="stable")
    start = np.searchsorted(par[order], np.arange(n + 1))
    out = succ[order].tolist()
    dist = np.full(n, np.inf)
    dist[init] = 0
    frontier = sorted(set(init.tolist()))
    d = 0
    while frontier:
        d += 1
        nxt = []
        for u in frontier:
            for v in out[start[u]:start[u + 1]]:
                if dist[v] == np.inf:
                    dist[v] = d
                    nxt.append(v)
        frontier = nxt
    return dist


class Exploration:
    """Breadth-first layers of the reachable states, extended on demand.

    ``layers[d]`` holds the sorted keys first reached at depth d; with ``parents``,
    ``parent[key] = (parent key, next-input index)`` of the first transition that reached it
    (in successor order, so a counterexample built from it is deterministic).
    """

    def __init__(self, model: Model, space: StateSpace, grid: InputGrid, *, drop_escapes: bool = False,
                 parents: bool = True) -> None:
        self.model, self.space, self.grid = model, space, grid
        self.drop_escapes = drop_escapes
        self.use_bitmap = space.total <= BITMAP_STATES
        self.visited_bits = np.zeros(space.total, dtype=bool) if self.use_bitmap else None
        self.visited_set: set[int] = set()
        self.parent: dict[int, tuple[int, int]] | None = {} if parents else None
        init_keys = space.initial_keys(model)
        self.layers: list[np.ndarray] = [init_keys]
        self._mark(init_keys)
        self.explored = int(init_keys.size)
        self.complete = False
        self._ahead: list[np.ndarray] = []  # layers found by the whole-graph search, handed out by extend()
        self._whole = False
        self._sizes: np.ndarray | None = None
        combos = int(np.prod([len(model.next[v]) for v in space.names])) if space.names else 1
        transitions = space.total * grid.size * combos
        if transitions <= WHOLE_GRAPH_TRANSITIONS and transitions * next_work(model) <= WHOLE_GRAPH_WORK:
            self._whole_graph()

    def _whole_graph(self) -> None:
        """Every layer at once: the transitions of every state (reachable or not) in one vectorised pass, then
        a breadth-first search in C. The parent of a state is the one the layered search would pick: the first
        transition into it from the layer before, in successor order (option combination, parent key, input)."""
        n = int(self.space.total)
        keys = np.arange(n, dtype=np.int64)
        succ, par, inp, combo, escapes = successors_ordered(self.model, self.space, keys, self.grid)
        init = self.layers[0]
        if len(succ) < WHOLE_GRAPH_SCIPY:
            dist = _bfs_depths(n, par, succ, init)
        else:
            from scipy.sparse import csr_matrix
            from scipy.sparse.csgraph import dijkstra
            g = csr_matrix((np.ones(len(succ)), (par, succ)), shape=(n, n))
            dist = dijkstra(g, unweighted=True, indices=init, min_only=True)
        reached = np.isfinite(dist)
        for from_keys, var in escapes:
            if reached[from_keys].any() and not self.drop_escapes:
                raise ModelError(f"model {self.model.name}: next value of {var} leaves its range")
        depth = np.where(reached, dist, -1).astype(np.int64)
        tree = (depth[par] >= 0) & (depth[succ] == depth[par] + 1)
        s, p, i, c = succ[tree], par[tree], inp[tree], combo[tree]
        order = np.lexsort((i, p, c, s))  # per target state, the first transition in successor order
        s, p, i = s[order], p[order], i[order]
        first = np.concatenate([[True], s[1:] != s[:-1]]) if len(s) else np.zeros(0, dtype=bool)
        if self.parent is not None:
            self.parent.update(zip(s[first].tolist(), zip(p[first].tolist(), i[first].tolist(), strict=True),
                                   strict=True))
        d_max = int(depth.max()) if n else 0
        by_depth = np.argsort(depth, kind="stable")
        bounds = np.searchsorted(depth[by_depth], np.arange(d_max + 2))
        self._ahead = [by_depth[bounds[d]:bounds[d + 1]] for d in range(1, d_max + 1)]
        self._ahead.reverse()  # popped from the end
        self._whole = True
        self._flat = by_depth[bounds[0]:]             # every reached key, by depth, sorted within a depth
        self._flat_depth = depth[self._flat]
        self._mark(self._flat)

    def flat(self, first: int, end: int) -> tuple[np.ndarray, np.ndarray]:
        """(keys, depth of each) of the layers first..end-1 of a whole-graph search, without joining layers."""
        a, b = np.searchsorted(self._flat_depth, [first, end])
        return self._flat[a:b], self._flat_depth[a:b]

    @property
    def whole(self) -> bool:
        """Every layer was found at once (:meth:`extend` only hands them out)."""
        return self._whole

    def layer_sizes(self) -> np.ndarray:
        """(len(layers),) int: states per layer found so far."""
        if self._sizes is None or len(self._sizes) != len(self.layers):
            self._sizes = np.array([len(x) for x in self.layers], dtype=np.int64)
        return self._sizes

    @property
    def depth(self) -> int:
        """The largest depth explored so far (the reachability diameter once ``complete``)."""
        return len(self.layers) - 1

    def _mark(self, keys: np.ndarray) -> None:
        if self.visited_bits is not None:
            self.visited_bits[keys] = True
        else:
            self.visited_set.update(int(k) for k in keys)

    def extend(self) -> bool:
        """Add the next layer; False when the exploration is complete."""
        if self.complete:
            return False
        if self._ahead:
            layer = self._ahead.pop()
            self.explored += int(layer.size)
            self.layers.append(layer)
            return True
        if self._whole:
            self.complete = True
            return False
        succ, par, inp = successors(self.model, self.space, self.layers[-1], self.grid, self.drop_escapes)
        if self.visited_bits is not None:
            new = ~self.visited_bits[succ]
        else:
            new = np.array([int(k) not in self.visited_set for k in succ], dtype=bool)
        succ, par, inp = succ[new], par[new], inp[new]
        succ, first = np.unique(succ, return_index=True)
        if succ.size == 0:
            self.complete = True
            return False
        self._mark(succ)
        if self.parent is not None:
            for k, p, i in zip(succ.tolist(), par[first].tolist(), inp[first].tolist(), strict=True):
                self.parent[k] = (p, i)
        self.explored += int(succ.size)
        self.layers.append(succ)
        return True
