"""A behaviour tree compiled explicitly into the pose graph every backend checks (docs/behaviour.md).

One graph node per reachable product state: the memory and status of every tree node, the blackboard and the
robot's pose. One graph step per tick of the root; a tick's nondeterministic choices (``"any"`` outcomes, a
motion's protective stop, timer expiry) give one step each. :mod:`.tick` ticks a state; this module explores
the states (:func:`_explore`), optionally merges those with one future (:func:`_quotient`) and builds the pose
graph (:func:`_materialize`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..motion import MAX_POSES, PoseGraph
from .tick import FAILURE, IDLE, RUNNING, SKIPPED, SUCCESS, Ticker, TickState, bb_key
from .tree import BehaviourError

if TYPE_CHECKING:
    from .spec import BehaviourSpec


@dataclass
class CompiledBehaviour:
    """The tree's executions as a pose graph.

    graph    : positions (P, 3) metres (joints (P, D) for an arm); ``start`` the start state; ``successors`` the
               ticks out of each state (a finished execution loops on itself); ``segment_names`` one per motion
               node and target (``"MainTree/Sequence/MoveL(target=pick_above)"``) and ``"start"``
    ticks    : (u, v) -> the leaves that returned a status in the tick u -> v, in tick order:
               ``{"node": path, "status": "SUCCESS" | "FAILURE" | "RUNNING" | "SKIPPED"}``
    finished : state -> the status the root returned ("SUCCESS", "FAILURE", or "SKIPPED"); it loops on itself
    n_states : the compiled pose count (ids at or above it are added later by motion refinement); it counts the
               aliases: a second tick from u into a state v already entered from u goes to a copy of v (same
               position and ticks out), so every (u, v) is one tick
    seconds  : how long compiling took
    """

    graph: PoseGraph
    ticks: dict[tuple[int, int], list[dict]]
    finished: dict[int, str]
    n_states: int = 0
    seconds: float = 0.0

    def behaviour_of(self, poses: Sequence[int]) -> list[dict]:
        """Events along a run of pose ids; ids >= ``n_states`` (motion refinement's) are skipped, so the step
        u -> new ... -> v is the tick (u, v). Each event gets ``"pose": u``, where the robot was."""
        ids = [int(p) for p in poses if int(p) < self.n_states]
        out: list[dict] = []
        for u, v in zip(ids[:-1], ids[1:], strict=True):
            out += [{**e, "pose": u} for e in self.ticks.get((u, v), [])]
        return out


def compile_behaviour(spec: BehaviourSpec, *, max_states: int = MAX_POSES,
                      minimize: bool = False) -> CompiledBehaviour:
    """Every reachable (tree memory, blackboard, pose) state of ``spec.tree``, one pose graph node each.

    ``minimize``: merge states with the same future (same position, and ticks with the same events into merged
    states: the bisimulation quotient, :func:`_quotient`); the executions, the observable of docs/behaviour.md,
    stay the same, with fewer poses to check. BehaviourError (file:line of the node) for: two motions moving in
    one tick (under a Parallel), a motion target that names no target, a reachable read of an unset entry, a node
    outside the subset, more than ``max_states`` states."""
    import time
    t0 = time.perf_counter()
    cc = Ticker(spec)
    try:
        lts = _explore(cc, spec, max_states)
    except RecursionError:   # a tick recurses per nesting level and per sibling it moves on to in one tick
        raise BehaviourError(spec.tree.file, spec.tree.line,
                             f"the tree ({len(cc.nodes)} nodes) nests too deeply or has too many children ticked "
                             f"in one tick to compile") from None
    if minimize:
        lts = _quotient(lts)
    graph, ticks, finished = _materialize(cc, spec, lts, max_states)
    return CompiledBehaviour(graph, ticks, finished, graph.n_poses, time.perf_counter() - t0)


@dataclass
class _Lts:
    """The explored states: position id, segment, final status (None: running) and the ticks out of each,
    (events key, events, next state), each distinct pair once."""

    pos: list[int]
    seg: list[int]
    final: list[str | None]
    trans: list[list[tuple[tuple, list[dict], int]]]


def _explore(cc: Ticker, spec: BehaviourSpec, max_states: int) -> _Lts:
    """Depth first over the states reachable from the start by ticks of the root."""
    n_nodes = len(cc.nodes)
    start = TickState([IDLE] * n_nodes, [None] * n_nodes, cc.initial_bb(), cc.target_pos[spec.start])

    def key_of(c: TickState, status: str) -> tuple:
        if status in (SUCCESS, FAILURE, SKIPPED):   # the execution ends: only the pose and status remain
            return ("done", status, c.pos)
        return ("run", tuple(c.st), tuple(c.mem), bb_key(c.bb), c.pos)

    lts = _Lts([start.pos], [0], [None], [[]])
    ids: dict[tuple, int] = {key_of(start, RUNNING): 0}
    ctxs: dict[int, TickState] = {0: start}
    frontier = [0]
    while frontier:
        u = frontier.pop()
        seen: set[tuple] = set()
        for status, c in cc.execute(0, ctxs.pop(u)):
            k = key_of(c, status)
            evkey = tuple((e["node"], e["status"]) for e in c.events)
            v = ids.get(k)
            if v is None:
                if len(lts.pos) >= max_states:
                    raise BehaviourError(spec.tree.file, spec.tree.line,
                                         f"the tree has more than {max_states} reachable states; simplify it or "
                                         f"raise the limit")
                v = ids[k] = len(lts.pos)
                lts.pos.append(c.pos)
                lts.seg.append(c.segment if c.segment >= 0 else lts.seg[u])
                lts.final.append(status if status in (SUCCESS, FAILURE, SKIPPED) else None)
                lts.trans.append([])
                if lts.final[v] is None:
                    ctxs[v] = TickState(c.st, c.mem, c.bb, c.pos)
                    frontier.append(v)
            if (evkey, v) not in seen:
                seen.add((evkey, v))
                lts.trans[u].append((evkey, c.events, v))
    return lts


def _quotient(lts: _Lts) -> _Lts:
    """The coarsest partition of the states that keeps position, final status and the ticks (events, block)
    out of each state: partition refinement until no block splits. One state per block represents it."""
    block = _renumber([(p, f) for p, f in zip(lts.pos, lts.final, strict=True)])
    while True:
        sig = [(block[u], frozenset((e, block[v]) for e, _, v in lts.trans[u])) for u in range(len(lts.pos))]
        new = _renumber(sig)
        if max(new) == max(block):
            break
        block = new
    rep: dict[int, int] = {}
    for u, b in enumerate(block):
        rep.setdefault(b, u)
    order = sorted(rep, key=lambda b: rep[b])          # the start's block (state 0) stays 0
    num = {b: i for i, b in enumerate(order)}
    out = _Lts([], [], [], [])
    for b in order:
        u = rep[b]
        out.pos.append(lts.pos[u])
        out.seg.append(lts.seg[u])
        out.final.append(lts.final[u])
        seen: set[tuple] = set()
        out.trans.append([])
        for e, evs, v in lts.trans[u]:
            if (e, num[block[v]]) not in seen:
                seen.add((e, num[block[v]]))
                out.trans[-1].append((e, evs, num[block[v]]))
    return out


def _renumber(keys: list) -> list[int]:
    ids: dict[Any, int] = {}
    return [ids.setdefault(k, len(ids)) for k in keys]


def _materialize(cc: Ticker, spec: BehaviourSpec, lts: _Lts, max_states: int
                 ) -> tuple[PoseGraph, dict[tuple[int, int], list[dict]], dict[int, str]]:
    """The pose graph of ``lts``: a node per state; a tick into a state already entered from the same state by
    another tick goes to a copy of it (an alias: same position, same ticks out), so each (u, v) is one tick."""
    pos, seg = list(lts.pos), list(lts.seg)
    n = len(pos)
    succ: list[list[int]] = [[] for _ in range(n)]
    ticks: dict[tuple[int, int], list[dict]] = {}
    finished: dict[int, str] = {}
    aliases: dict[tuple, int] = {}
    alias_of: dict[int, int] = {}
    for u in range(n):
        f = lts.final[u]
        if f is not None:
            finished[u] = f
            succ[u].append(u)
            ticks[(u, u)] = []
        for e, evs, v in lts.trans[u]:
            if (u, v) in ticks:
                a = aliases.get((v, e))
                if a is None:
                    if len(pos) >= max_states:
                        raise BehaviourError(spec.tree.file, spec.tree.line,
                                             f"the tree has more than {max_states} reachable states; simplify it "
                                             f"or raise the limit")
                    a = aliases[(v, e)] = len(pos)
                    alias_of[a] = v
                    pos.append(pos[v])
                    seg.append(seg[v])
                    succ.append([])
                v = a
            ticks[(u, v)] = evs
            succ[u].append(v)
    for a, v in alias_of.items():   # an alias ticks on as its state does
        if v in finished:
            finished[a] = finished[v]
            succ[a] = [a]
            ticks[(a, a)] = []
        else:
            succ[a] = list(succ[v])
            for w in succ[v]:
                ticks[(a, w)] = ticks[(v, w)]
    configs = np.asarray([cc.cfg[p] for p in pos], dtype=float)
    seg_of = np.asarray(seg, dtype=np.int64)
    successors = [tuple(s) for s in succ]
    if spec.point is not None:
        graph = PoseGraph(np.asarray(spec.point(configs), dtype=float), seg_of, list(cc.segments), successors, 0,
                          configs)
    else:
        graph = PoseGraph(configs, seg_of, list(cc.segments), successors, 0)
    return graph, ticks, finished
