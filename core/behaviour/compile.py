"""A behaviour tree compiled into the pose graph every backend checks (docs/behaviour.md).

One graph node per reachable tree state: the memory and status of every tree node, which blackboard entries are
set, and the robot's pose; the entries' values are the graph's variables, so the model checker explores them.
One graph step per tick of the root; a tick's nondeterministic choices (``"any"`` outcomes, a motion's
protective stop, timer expiry) give one step each, and the values it reads give its guard, those it writes its
update. :mod:`.tick` ticks a state; this module explores the states (:func:`_explore`), optionally merges those
with one future (:func:`_quotient`) and builds the pose graph (:func:`_materialize`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..motion import MAX_POSES, PoseGraph
from .board import Board, Fork, value_key
from .script import Value
from .tick import FAILURE, IDLE, SKIPPED, SUCCESS, Ticker, TickState
from .tree import BehaviourError

if TYPE_CHECKING:
    from .spec import BehaviourSpec


@dataclass
class CompiledBehaviour:
    """The tree's executions as a pose graph whose variables are the blackboard's entries.

    graph    : positions (P, 3) metres (joints (P, D) for an arm); ``start`` the start state; ``successors`` the
               ticks out of each tree state (a finished execution loops on itself); ``segment_names`` one per
               motion node and target (``"MainTree/Sequence/MoveL(target=pick_above)"``) and ``"start"``;
               ``variables`` one per blackboard entry (``bb0``, ``bb1``, ...), with the ``guards`` and
               ``updates`` of the ticks that read and write them (docs/behaviour.md, "The blackboard")
    ticks    : (u, v) -> the leaves that returned a status in the tick u -> v, in tick order:
               ``{"node": path, "status": "SUCCESS" | "FAILURE" | "RUNNING" | "SKIPPED"}``
    finished : state -> the status the root returned ("SUCCESS", "FAILURE", or "SKIPPED"); it loops on itself
    entries  : model variable -> (the blackboard entry's name, its values by index); index len(values), where
               the variable's range has it, is "not set yet"
    enumerated : the entries whose values are part of the tree states instead (:func:`_explore`)
    n_states : the compiled pose count (ids at or above it are added later by motion refinement); it counts the
               aliases: a second tick from u into a state v already entered from u with other events goes to a
               copy of v (same position and ticks out), so every (u, v) has one list of events
    seconds  : how long compiling took
    """

    graph: PoseGraph
    ticks: dict[tuple[int, int], list[dict]]
    finished: dict[int, str]
    entries: dict[str, tuple[str, list[Value]]] = field(default_factory=dict)
    enumerated: list[str] = field(default_factory=list)
    n_states: int = 0
    seconds: float = 0.0

    def behaviour_of(self, poses: Sequence[int], values: Mapping[str, Sequence[int]] | None = None) -> list[dict]:
        """Events along a run of pose ids; ids >= ``n_states`` (motion refinement's) are skipped, so the step
        u -> new ... -> v is the tick (u, v). Each event gets ``"pose": u``, where the robot was, and with
        ``values`` (the graph's variables along the run, as a trace has them) ``"blackboard"``: the entries
        when the tick began."""
        at = [k for k, p in enumerate(poses) if int(p) < self.n_states]
        out: list[dict] = []
        for a, b in zip(at[:-1], at[1:], strict=True):
            u, v = int(poses[a]), int(poses[b])
            extra = {} if not values or not self.entries else \
                {"blackboard": self.blackboard({x: int(values[x][a]) for x in self.entries})}
            out += [{**e, "pose": u, **extra} for e in self.ticks.get((u, v), [])]
        return out

    def blackboard(self, values: Mapping[str, int]) -> dict[str, Value]:
        """The blackboard as a valuation of the model's variables gives it (unset entries left out)."""
        out: dict[str, Value] = {}
        for x, (name, vals) in self.entries.items():
            i = int(values[x])
            if i < len(vals):
                out[name] = vals[i]
        return out


def compile_behaviour(spec: BehaviourSpec, *, max_states: int = MAX_POSES, minimize: bool = False,
                      symbolic: bool | None = None) -> CompiledBehaviour:
    """Every reachable tree state (the memory and status of every node, which entries are set, the pose) of
    ``spec.tree``, one pose graph node each; the entries' values are the graph's variables.

    ``symbolic``: True keeps the entries as variables (where they close: :func:`_explore`), False enumerates
    their values into the tree states (no variables: the explicit product the variables are tested against),
    None follows ``spec.blackboard`` ("auto": variables unless the product is a much smaller model). ``minimize``: merge states with the same future
    (same position, and ticks with the same events, guards and updates into merged states: the bisimulation
    quotient, :func:`_quotient`); the executions, the observable of docs/behaviour.md, stay the same, with fewer
    poses to check. BehaviourError (file:line of the node) for: two motions moving in one tick (under a
    Parallel), a motion target that names no target, a read of an unset entry, a node outside the subset, an
    more than ``max_states`` states. The errors are those of
    any tree state the compiler reaches, for any values of the entries it reads."""
    import time
    t0 = time.perf_counter()
    cc = Ticker(spec)
    try:
        mode = spec.blackboard if symbolic is None else "variables" if symbolic else "enumerated"
        lts = _explore(cc, spec, max_states, mode)
    except RecursionError:   # a tick recurses per nesting level and per sibling it moves on to in one tick
        raise BehaviourError(spec.tree.file, spec.tree.line,
                             f"the tree ({len(cc.nodes)} nodes) nests too deeply or has too many children ticked "
                             f"in one tick to compile") from None
    if minimize:
        lts = _quotient(lts)
    graph, ticks, finished, entries = _materialize(cc, spec, lts, max_states)
    return CompiledBehaviour(graph, ticks, finished, entries, lts.enumerated, graph.n_poses,
                             time.perf_counter() - t0)


#: values one blackboard entry may take as a model variable; with more it is enumerated with the tree state
SYMBOLIC_VALUES = 64
#: new tree states found by ticks that forked on one entry's values; with more that entry is enumerated
SYMBOLIC_STATES = 5_000

# a value and its type, an entry's (name, value), a guard (alternatives of conjunctions), an update
_Val = tuple[str, Value]
_Test = tuple[str, _Val]
_Guard = tuple[tuple[_Test, ...], ...] | None


@dataclass
class _Edge:
    events_key: tuple
    events: list[dict]
    to: int
    guard: _Guard          # None: every valuation
    update: tuple[_Test, ...]


@dataclass
class _Lts:
    """The explored states: position id, segment, final status (None: running), the ticks out of each, and
    the blackboard: per entry its values (typed keys, in the order found) and whether it is set at the start."""

    pos: list[int]
    seg: list[int]
    final: list[str | None]
    trans: list[list[_Edge]]
    domains: dict[str, list[_Val]] = field(default_factory=dict)
    initial: dict[str, _Val] = field(default_factory=dict)
    enumerated: list[str] = field(default_factory=list)


class _Unbounded(Exception):  # noqa: N818 (the compiler's signal to enumerate an entry with the tree state)
    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.name = name


def _explore(cc: Ticker, spec: BehaviourSpec, max_states: int, mode: str) -> _Lts:
    """The tree states, with the entries kept as variables where that stays small. Forking on an entry's values
    reaches tree states no execution reaches (the checker finds them unreachable); where that grows without
    end (a ``_while`` on a flag makes a motion stoppable anywhere, and every stop is a new start: more than
    :data:`SYMBOLIC_STATES` found by forks on one entry) or an entry takes more than :data:`SYMBOLIC_VALUES`
    values (a counter bounded only by a Retry's count in the tree state), that entry is enumerated with the
    tree state instead, and the exploration restarts. ``mode`` "auto", last: when the variables' model is
    large (:data:`PRODUCT_MIN_SIZE`, :func:`_size`) and the explicit product's is :data:`PRODUCT_GAIN` times
    smaller (a counter stepped by ``x := x + 1`` is a guarded step per value; forks reach many tree states no
    execution does), every entry is enumerated: the same executions, a smaller model. "enumerated": the
    product."""
    concrete: set[str] = set()
    while True:
        try:
            lts = _explore_with(cc, spec, max_states, None if mode == "enumerated" else frozenset(concrete))
            lts.enumerated = sorted(concrete)
            break
        except _Unbounded as u:
            concrete.add(u.name)
    size = _size(lts)
    if mode != "auto" or not lts.domains or size < PRODUCT_MIN_SIZE:
        return lts
    try:   # within a budget: the product only wins when it is small
        product = _explore_with(cc, spec, min(max_states, size // PRODUCT_GAIN + 1), None, give_up=True)
    except _OverBudget:
        return lts
    if _size(product) * PRODUCT_GAIN <= size:
        product.enumerated = sorted(set(lts.domains) | concrete)
        return product
    return lts


#: "auto": the explicit product replaces the variables when their model has at least this size ...
PRODUCT_MIN_SIZE = 10_000
#: ... and the product's is at least this many times smaller
PRODUCT_GAIN = 2


class _OverBudget(Exception):  # noqa: N818 (the compiler's signal that a candidate exploration is too big)
    pass


def _size(lts: _Lts) -> int:
    """What the model's steps cost: per step one, plus its guard's tests and its update's writes (the step
    choice of ``core.encode.transitions`` has a branch per guarded step, its tests, and one per write)."""
    return sum(1 + sum(len(t) for t in (e.guard or ())) + len(e.update) for trans in lts.trans for e in trans)


def _explore_with(cc: Ticker, spec: BehaviourSpec, max_states: int, concrete: frozenset[str] | None, *,
                  give_up: bool = False) -> _Lts:
    """Depth first over the tree states reachable from the start by ticks of the root.

    A tree state is ticked with a :class:`Board` that knows which entries are set and the values of the
    entries in ``concrete`` (None: all), not the others': a read of one of those forks the tick over the
    values it can have (those found so far: when a tick writes a new value, the states that read the entry are
    ticked again). A tick's guard is the values it assumed, its update what it wrote to them. An entry found
    with more than :data:`SYMBOLIC_VALUES` values, or whose forks found more than :data:`SYMBOLIC_STATES` new
    states, raises :class:`_Unbounded`; ``give_up``: more than ``max_states`` states raises :class:`_OverBudget`
    (not an error)."""
    n_nodes = len(cc.nodes)
    bb0 = cc.initial_bb()
    start_pos = cc.target_pos[spec.start]

    def is_concrete(name: str) -> bool:
        return concrete is None or name in concrete

    domains: dict[str, list[_Val]] = {k: [value_key(v)] for k, v in bb0.items() if not is_concrete(k)}
    readers: dict[str, set[int]] = {}
    blame: dict[str, int] = {}   # entry -> new states found by ticks that assumed a value of it

    def data_key(present: frozenset[str], values: Mapping[str, Value]) -> tuple:
        return present, tuple(sorted((k, value_key(v)) for k, v in values.items()))

    def key_of(c: TickState, status: str, present: frozenset[str], values: Mapping[str, Value]) -> tuple:
        if status in (SUCCESS, FAILURE, SKIPPED):   # the execution ends: only the pose and status remain
            return ("done", status, c.pos)
        return ("run", tuple(c.st), tuple(c.mem), data_key(present, values), c.pos)

    lts = _Lts([start_pos], [0], [None], [[]], domains,
               {k: value_key(v) for k, v in bb0.items() if not is_concrete(k)})
    values0 = {k: v for k, v in bb0.items() if is_concrete(k)}
    idle, none = (IDLE,) * n_nodes, (None,) * n_nodes
    ids: dict[tuple, int] = {("run", idle, none, data_key(frozenset(bb0), values0), start_pos): 0}
    ctxs: dict[int, tuple] = {0: (idle, none, frozenset(bb0), values0, start_pos)}
    frontier, queued = [0], {0}
    while frontier:
        u = frontier.pop()
        queued.discard(u)
        st, mem, present, values, pos = ctxs[u]
        grown: set[str] = set()
        groups: dict[tuple, tuple[_Edge, list[tuple[_Test, ...]]]] = {}
        for assumed, status, c in _ticks(cc, st, mem, present, values, pos, domains, readers, u):
            board = cast(Board, c.bb)
            changed = board.update()
            upd = {k: v for k, v in changed.items() if not is_concrete(k)}
            for name, val in upd.items():
                if value_key(val) not in domains.setdefault(name, []):
                    if len(domains[name]) >= SYMBOLIC_VALUES:
                        raise _Unbounded(name)
                    domains[name].append(value_key(val))
                    grown.add(name)
            update = tuple(sorted((k, value_key(v)) for k, v in upd.items()))
            # an entry with one value so far needs no test (if it gets more, this state is ticked again)
            test = tuple(sorted((k, value_key(v)) for k, v in assumed.items()
                                if not is_concrete(k) and len(domains[k]) > 1))
            now_present = present | frozenset(board.written)
            now_values = {**values, **{k: v for k, v in changed.items() if is_concrete(k)}}
            skey = key_of(c, status, now_present, now_values)
            evkey = tuple((e["node"], e["status"]) for e in c.events)
            v = ids.get(skey)
            if v is None:
                for name, _ in test:
                    blame[name] = blame.get(name, 0) + 1
                    if blame[name] >= SYMBOLIC_STATES:
                        raise _Unbounded(name)
                if len(lts.pos) >= max_states:
                    if give_up:
                        raise _OverBudget()
                    raise BehaviourError(spec.tree.file, spec.tree.line,
                                         f"the tree has more than {max_states} reachable states; simplify it or "
                                         f"raise the limit")
                v = ids[skey] = len(lts.pos)
                lts.pos.append(c.pos)
                lts.seg.append(c.segment if c.segment >= 0 else lts.seg[u])
                lts.final.append(status if status in (SUCCESS, FAILURE, SKIPPED) else None)
                lts.trans.append([])
                if lts.final[v] is None:
                    ctxs[v] = (tuple(c.st), tuple(c.mem), now_present, now_values, c.pos)
                    frontier.append(v)
                    queued.add(v)
            got = groups.get((evkey, v, update))
            if got is None:
                groups[(evkey, v, update)] = (_Edge(evkey, c.events, v, None, update), [test])
            elif test not in got[1]:
                got[1].append(test)
        lts.trans[u] = [dataclasses.replace(e, guard=_simplify(tests, domains)) for e, tests in groups.values()]
        for name in sorted(grown):   # the states that read an entry see its new value (in a fixed order)
            for r in readers.get(name, ()):
                if r not in queued:
                    frontier.append(r)
                    queued.add(r)
    return lts


def _ticks(cc: Ticker, st: tuple, mem: tuple, present: frozenset[str], values: Mapping[str, Value], pos: int,
           domains: dict[str, list[_Val]], readers: dict[str, set[int]], u: int
           ) -> list[tuple[dict[str, Value], str, TickState]]:
    """Every (assumed values, status, state) a tick of the root from this tree state ends in; an entry's read
    without a value ticks again with each of its values assumed (first value first)."""
    out: list[tuple[dict[str, Value], str, TickState]] = []
    work: list[dict[str, Value]] = [dict(values)]
    while work:
        assumed = work.pop()
        try:
            done = list(cc.execute(0, TickState(list(st), list(mem), Board(present, assumed), pos)))
        except Fork as f:
            readers.setdefault(f.name, set()).add(u)
            work += [{**assumed, f.name: val} for _, val in reversed(domains[f.name])]
            continue
        out += [(assumed, s, c) for s, c in done]
    return out


def _simplify(tests: list[tuple[_Test, ...]], domains: dict[str, list[_Val]]) -> _Guard:
    """The alternatives ``tests`` with an entry dropped wherever they list all its values and agree otherwise
    (pass after pass, one entry at a time, until none drops), then those implied by another dropped; None when
    one alternative is empty (always)."""
    alts = {frozenset(t) for t in tests}
    changed = True
    while changed:
        changed = False
        for x in sorted({x for a in alts for x, _ in a}):
            groups: dict[frozenset, set[_Val]] = {}
            for a in alts:
                val = next((v for y, v in a if y == x), None)
                if val is not None:
                    groups.setdefault(a - {(x, val)}, set()).add(val)
            for rest, vals in groups.items():   # disjoint groups: the order they merge in does not matter
                if len(vals) == len(domains[x]):
                    alts -= {rest | {(x, v)} for v in vals}
                    alts.add(rest)
                    changed = True
    if frozenset() in alts:
        return None
    if len(alts) <= ABSORB_MAX:   # quadratic; the guard means the same without it
        alts = {a for a in alts if not any(b < a for b in alts)}
    return tuple(sorted(tuple(sorted(a)) for a in alts))


#: guards with more alternatives are left without dropping the implied ones
ABSORB_MAX = 512


def _quotient(lts: _Lts) -> _Lts:
    """The coarsest partition of the states that keeps position, final status and the ticks (events, guard,
    update, block) out of each state: partition refinement until no block splits. One state per block
    represents it."""
    block = _renumber([(p, f) for p, f in zip(lts.pos, lts.final, strict=True)])
    while True:
        sig = [(block[u], frozenset((e.events_key, e.guard, e.update, block[e.to]) for e in lts.trans[u]))
               for u in range(len(lts.pos))]
        new = _renumber(sig)
        if max(new) == max(block):
            break
        block = new
    rep: dict[int, int] = {}
    for u, b in enumerate(block):
        rep.setdefault(b, u)
    order = sorted(rep, key=lambda b: rep[b])          # the start's block (state 0) stays 0
    num = {b: i for i, b in enumerate(order)}
    out = _Lts([], [], [], [], lts.domains, lts.initial, lts.enumerated)
    for b in order:
        u = rep[b]
        out.pos.append(lts.pos[u])
        out.seg.append(lts.seg[u])
        out.final.append(lts.final[u])
        seen: set[tuple] = set()
        out.trans.append([])
        for e in lts.trans[u]:
            key = (e.events_key, e.guard, e.update, num[block[e.to]])
            if key not in seen:
                seen.add(key)
                out.trans[-1].append(dataclasses.replace(e, to=num[block[e.to]]))
    return out


def _renumber(keys: list) -> list[int]:
    ids: dict[Any, int] = {}
    return [ids.setdefault(k, len(ids)) for k in keys]


def _materialize(cc: Ticker, spec: BehaviourSpec, lts: _Lts, max_states: int
                 ) -> tuple[PoseGraph, dict[tuple[int, int], list[dict]], dict[int, str],
                            dict[str, tuple[str, list[Value]]]]:
    """The pose graph of ``lts``: a node per state; a tick into a state already entered from the same state by
    a tick with other events goes to a copy of it (an alias: same position, same ticks out), so each (u, v) has
    one list of events. Entries become variables ``bb0, bb1, ...`` (in name order), values their indices."""
    # an entry set at the start that never takes another value is a constant, not a variable
    names = sorted(n for n in lts.domains if len(lts.domains[n]) > 1 or n not in lts.initial)
    var = {name: f"bb{i}" for i, name in enumerate(names)}
    index = {name: {val: j for j, val in enumerate(lts.domains[name])} for name in names}
    variables = {var[n]: len(lts.domains[n]) + (n not in lts.initial) for n in names}
    initial = {var[n]: index[n][lts.initial[n]] if n in lts.initial else len(lts.domains[n]) for n in names}
    entries = {var[n]: (n, [v for _, v in lts.domains[n]]) for n in names}

    def tests(t: tuple[_Test, ...]) -> tuple[tuple[str, int], ...]:
        return tuple((var[x], index[x][val]) for x, val in t if x in var)

    pos, seg = list(lts.pos), list(lts.seg)
    n = len(pos)
    succ: list[list[int]] = [[] for _ in range(n)]
    guards: dict[tuple[int, int], tuple[tuple[tuple[str, int], ...], ...]] = {}
    updates: dict[tuple[int, int], tuple[tuple[str, int], ...]] = {}
    ticks: dict[tuple[int, int], list[dict]] = {}
    keys: dict[tuple[int, int], tuple] = {}
    finished: dict[int, str] = {}
    aliases: dict[tuple, int] = {}
    alias_of: dict[int, int] = {}
    for u in range(n):
        f = lts.final[u]
        if f is not None:
            finished[u] = f
            succ[u].append(u)
            ticks[(u, u)], keys[(u, u)] = [], ()
        for e in lts.trans[u]:
            v = e.to
            if (u, v) in keys and keys[(u, v)] != e.events_key:
                a = aliases.get((v, e.events_key))
                if a is None:
                    if len(pos) >= max_states:
                        raise BehaviourError(spec.tree.file, spec.tree.line,
                                             f"the tree has more than {max_states} reachable states; simplify it "
                                             f"or raise the limit")
                    a = aliases[(v, e.events_key)] = len(pos)
                    alias_of[a] = v
                    pos.append(pos[v])
                    seg.append(seg[v])
                    succ.append([])
                v = a
            ticks[(u, v)], keys[(u, v)] = e.events, e.events_key
            j = len(succ[u])
            succ[u].append(v)
            if e.guard is not None:
                guards[(u, j)] = tuple(tests(t) for t in e.guard)
            if tests(e.update):
                updates[(u, j)] = tests(e.update)
    for a, v in alias_of.items():   # an alias ticks on as its state does
        if v in finished:
            finished[a] = finished[v]
            succ[a] = [a]
            ticks[(a, a)] = []
        else:
            succ[a] = list(succ[v])
            for j, w in enumerate(succ[v]):
                ticks[(a, w)] = ticks[(v, w)]
                if (v, j) in guards:
                    guards[(a, j)] = guards[(v, j)]
                if (v, j) in updates:
                    updates[(a, j)] = updates[(v, j)]
    configs = np.asarray([cc.cfg[p] for p in pos], dtype=float)
    seg_of = np.asarray(seg, dtype=np.int64)
    successors = [tuple(s) for s in succ]
    if spec.point is not None:
        graph = PoseGraph(np.asarray(spec.point(configs), dtype=float), seg_of, list(cc.segments), successors, 0,
                          configs)
    else:
        graph = PoseGraph(configs, seg_of, list(cc.segments), successors, 0)
    graph.variables, graph.initial, graph.guards, graph.updates = variables, initial, guards, updates
    return graph, ticks, finished, entries
