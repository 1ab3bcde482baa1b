"""Poses sampled along the segments, and the pose graph that is the robot's behaviour.

The pose graph is built once per scenario; it is the same in every iteration of
the refinement loop (only the environment changes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from .errors import InputError


#: more poses than this is almost surely a mistaken step (and would exhaust memory)
MAX_POSES = 200_000


class MotionError(InputError):
    """The motion cannot be sampled as asked (for example, far too many poses)."""


def count_poses(waypoints: np.ndarray, step: float) -> int:
    """How many poses :func:`sample_polyline` makes, without making them."""
    w = np.asarray(waypoints, dtype=float)
    lengths = np.linalg.norm(np.diff(w, axis=0), axis=1)
    # in floats: a tiny step gives a huge (even infinite) count, which must compare, not overflow
    with np.errstate(over="ignore", divide="ignore"):
        n = 1.0 + sum(max(1.0, float(np.ceil(l / step - 1e-9))) for l in lengths if l > 0)
    return int(n) if n <= 2**62 else 2**62


def sample_polyline(waypoints: np.ndarray, step: float) -> np.ndarray:
    """(k, 3) waypoints, metres -> (n, 3) poses at most ``step`` apart along the polyline.

    Every waypoint is a pose (so both end points are); each edge is cut into equal
    parts. Repeated waypoints give no extra pose.
    """
    waypoints = np.asarray(waypoints, dtype=float)
    out = [waypoints[:1]]
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        length = float(np.linalg.norm(b - a))
        if length == 0.0:
            continue
        n = max(1, int(np.ceil(length / step - 1e-9)))
        t = np.arange(1, n + 1, dtype=float)[:, None] / n
        out.append(a + t * (b - a))
    return np.concatenate(out)


@dataclass
class PoseGraph:
    """The behaviour: poses and who may follow whom.

    positions  : (P, 3) float, metres, the sphere centre at each pose
    segment_of : (P,) int, index into ``segment_names``
    successors : list of P int tuples; a pose with no successor is never produced
                 (a run that ends keeps the robot at its last pose: a self-loop)
    start      : the initial pose id
    joints     : (P, D) float, an arm's joint values per pose (radians / metres), or None for a gripper
                 (then the configuration is the position); ``positions`` are then the tool point's
    variables  : the behaviour's state besides the pose (a behaviour tree's blackboard entries): model variable
                 name -> its number of values (it ranges over 0..n-1); ``initial`` its value at the start
    guards     : (pose p, index j into successors[p]) -> when that step may be taken: alternatives, each a
                 conjunction of (variable, value) tests; a step with no entry may always be taken. The steps out
                 of a pose that some valuation allows are never none (a behaviour tree's tick always ends)
    updates    : (p, j) -> the (variable, value) pairs that step sets; the others keep their values

    The robot moves on the straight line between consecutive configurations (Cartesian for the gripper,
    joint space for an arm). Guards and updates stay on their (p, j) when motion refinement cuts the step
    p -> successors[p][j]: its first piece keeps the index j.
    """

    positions: np.ndarray
    segment_of: np.ndarray
    segment_names: list[str]
    successors: list[tuple[int, ...]]
    start: int
    joints: np.ndarray | None = None
    #: bumped by every change of the poses or successors (what caches of the graph follow)
    version: int = 0
    variables: dict[str, int] = field(default_factory=dict)
    initial: dict[str, int] = field(default_factory=dict)
    guards: dict[tuple[int, int], tuple[tuple[tuple[str, int], ...], ...]] = field(default_factory=dict)
    updates: dict[tuple[int, int], tuple[tuple[str, int], ...]] = field(default_factory=dict)

    @property
    def n_poses(self) -> int:
        return len(self.positions)

    @property
    def configs(self) -> np.ndarray:
        """(P, D): what the robot's motion interpolates (joint values for an arm, else positions)."""
        return self.positions if self.joints is None else self.joints

    def moves(self, p: int, values: Mapping[str, int]) -> list[tuple[int, int, dict[str, int]]]:
        """The steps out of pose ``p`` when the variables hold ``values``: (index j, successor, new values).

        The meaning of ``guards`` and ``updates`` that the model's encoding (core.encode) must have."""
        out = []
        for j, q in enumerate(self.successors[p]):
            g = self.guards.get((p, j))
            if g is None or any(all(values[x] == v for x, v in alt) for alt in g):
                out.append((j, q, {**values, **dict(self.updates.get((p, j), ()))}))
        return out

    def edges(self) -> list[tuple[int, int]]:
        """Every step (p, q), p != q."""
        return [(p, q) for p, succ in enumerate(self.successors) for q in succ if q != p]

    def max_spacing(self) -> float:
        """Largest distance (metres) between a pose and one of its successors."""
        gaps = [np.linalg.norm(self.positions[s] - self.positions[p])
                for p, succ in enumerate(self.successors) for s in succ]
        return float(max(gaps, default=0.0))

    def inflation(self) -> np.ndarray:
        """(P,) metres: half the longest step into or out of each pose.

        Every point of a step p -> q is within |q - p| / 2 of p or of q, so a sphere inflated by
        this much at every pose covers the whole motion (docs/geometry.md)."""
        h = np.zeros(self.n_poses)
        for p, succ in enumerate(self.successors):
            for q in succ:
                half = 0.5 * float(np.linalg.norm(self.positions[q] - self.positions[p]))
                h[p] = max(h[p], half)
                h[q] = max(h[q], half)
        return h

    def edges_of(self, poses: Sequence[int]) -> list[tuple[int, int]]:
        """The steps (p, q), p != q, into or out of any of ``poses``, each once, in id order."""
        want = set(int(p) for p in poses)
        out = {(p, q) for p, succ in enumerate(self.successors) for q in succ
               if q != p and (p in want or q in want)}
        return sorted(out)

    def resample(self, parts: Mapping[tuple[int, int], int | Sequence[float]],
                 point: Callable[[np.ndarray], np.ndarray] | None = None) -> list[int]:
        """Motion refinement: cut steps (p, q) in place, each into ``parts[(p, q)]`` equal steps or at the
        given fractions (increasing, strictly between 0 and 1).

        The new poses lie on the straight step and get the next free ids (existing ids never change);
        they belong to the segment of the step's target pose. For an arm the new joint values lie on the
        joint-space step and ``point`` (joints (n, D) -> (n, 3)) gives their positions. Returns the new ids."""
        if self.joints is not None and point is None:
            raise ValueError("resampling an arm's motion needs its point function")
        cfg = self.configs
        pos, seg, new, jnt = [self.positions], [self.segment_of], [], [cfg]
        n = self.n_poses
        for (p, q), k in sorted(parts.items()):
            t = (np.arange(1, k, dtype=float) / k if isinstance(k, (int, np.integer))
                 else np.asarray(k, dtype=float))
            if not len(t) or q not in self.successors[p]:
                continue
            c = cfg[p] + t[:, None] * (cfg[q] - cfg[p])
            jnt.append(c)
            pos.append(c if point is None else point(c))
            seg.append(np.full(len(t), self.segment_of[q]))
            ids = list(range(n, n + len(t)))
            self.successors[p] = tuple(ids[0] if s == q else s for s in self.successors[p])
            self.successors.extend([(i + 1,) for i in ids[:-1]] + [(q,)])
            new += ids
            n += len(t)
        self.positions = np.concatenate(pos)
        self.segment_of = np.concatenate(seg)
        self.version += 1
        if self.joints is not None:
            self.joints = np.concatenate(jnt)
        return new

    def first_state(self) -> tuple[int, tuple[tuple[str, int], ...]]:
        """The start as a state of the behaviour: (pose, the variables' values as sorted pairs)."""
        return self.start, tuple(sorted(self.initial.items()))

    def next_states(self, state: tuple[int, tuple[tuple[str, int], ...]]
                    ) -> list[tuple[int, tuple[int, tuple[tuple[str, int], ...]]]]:
        """The steps out of a state (:meth:`first_state`'s form): (the pose it enters, the state it enters),
        by :meth:`moves`."""
        p, vals = state
        return [(q, (q, tuple(sorted(new.items())))) for _, q, new in self.moves(p, dict(vals))]

    def reachable_steps(self, limit: int = 2_000_000) -> set[tuple[int, int]] | None:
        """The steps (p, q), p != q, some run from the start takes: a search over (pose, variables' values)
        through :meth:`next_states`. None when it would visit more than ``limit`` states (then every step is
        drawn)."""
        first = self.first_state()
        seen, todo, out = {first}, [first], set()
        while todo:
            state = todo.pop()
            for q, nxt in self.next_states(state):
                if q != state[0]:
                    out.add((state[0], q))
                if nxt not in seen:
                    if len(seen) >= limit:
                        return None
                    seen.add(nxt)
                    todo.append(nxt)
        return out

    def segment_lines(self) -> list[np.ndarray]:
        """Per segment, its steps as a polyline to draw: (k, 3) metres, NaN rows between pieces that do not
        join. A step belongs to its target pose's segment. Built from the edges, so it is right where poses of
        one segment are not one chain (a behaviour tree's motion starting from many places, refined poses);
        only the steps a run can take (:meth:`reachable_steps`: a tree's graph has poses only values the
        checker never meets lead to)."""
        by_seg: list[dict[int, list[int]]] = [{} for _ in self.segment_names]
        taken = self.reachable_steps()
        for p, q in self.edges() if taken is None else sorted(taken):
            by_seg[int(self.segment_of[q])].setdefault(p, []).append(q)
        lines = []
        for nxt in by_seg:
            into = {q for qs in nxt.values() for q in qs}
            starts = sorted(p for p in nxt if p not in into) + sorted(nxt)  # chain heads first, then any rest
            pieces: list[list[int]] = []
            for p in starts:
                while nxt.get(p):
                    piece = [p]
                    while nxt.get(piece[-1]):  # follow unused steps as far as they go
                        piece.append(nxt[piece[-1]].pop(0))
                    pieces.append(piece)
            pts = []
            for k, piece in enumerate(pieces):
                if k:
                    pts.append(np.full((1, 3), np.nan))
                pts.append(self.positions[piece])
            lines.append(np.concatenate(pts) if pts else np.zeros((0, 3)))
        return lines

    def split_around(self, pose: int, point: Callable[[np.ndarray], np.ndarray] | None = None) -> list[int]:
        """Cut every step into or out of ``pose`` at its midpoint (its inflation halves)."""
        return self.resample({e: 2 for e in self.edges_of([pose])}, point)

    def copy(self) -> PoseGraph:
        return PoseGraph(self.positions.copy(), self.segment_of.copy(), list(self.segment_names),
                         list(self.successors), self.start, None if self.joints is None else self.joints.copy(),
                         0, dict(self.variables), dict(self.initial), dict(self.guards), dict(self.updates))



def build_pose_graph(segments: Sequence[tuple[str, np.ndarray]], start: str,
                     successors: Mapping[str, Sequence[str]], step: float, *,
                     sample: Callable[[np.ndarray], np.ndarray] | None = None,
                     count: Callable[[np.ndarray], int] | None = None,
                     point: Callable[[np.ndarray], np.ndarray] | None = None) -> PoseGraph:
    """Sample every segment and link them.

    segments   : (name, (k, D) waypoints) in file order: positions (D = 3), or an arm's joint values
    successors : segment name -> names that may follow it (a choice is nondeterministic)
    sample, count : waypoints -> poses (n, D), and their number without making them (default: Cartesian,
                 at most ``step`` apart); point: joints (n, D) -> positions (n, 3), given for an arm

    A successor starts where its predecessor ends, so the predecessor's last pose
    leads to the successor's second pose (its first would repeat the position).
    """
    sample = sample or (lambda w: sample_polyline(w, step))
    count = count or (lambda w: count_poses(w, step))
    total = sum(count(w) for _, w in segments)
    if total > MAX_POSES:
        raise MotionError(f"motion.step = {step!r}: gives {total:.3g} poses, over the limit of {MAX_POSES}; "
                          f"increase the step")
    names = [n for n, _ in segments]
    order = [start] + [n for n in names if n != start]  # the start segment's first pose is pose 0
    wp = dict(segments)
    first: dict[str, int] = {}
    pos: list[np.ndarray] = []
    seg_of: list[np.ndarray] = []
    for name in order:
        poses = sample(wp[name])
        first[name] = sum(len(p) for p in pos)
        pos.append(poses)
        seg_of.append(np.full(len(poses), names.index(name)))
    positions = np.concatenate(pos)
    succ: list[tuple[int, ...]] = []
    for name, poses in zip(order, pos, strict=True):
        f, n = first[name], len(poses)
        for i in range(n - 1):
            succ.append((f + i + 1,))
        nxt = successors.get(name, [])
        if nxt:
            succ.append(tuple(first[m] + 1 if len(pos[order.index(m)]) > 1 else first[m] for m in nxt))
        else:
            succ.append((f + n - 1,))
    if point is not None:
        return PoseGraph(point(positions), np.concatenate(seg_of), names, succ, first[start], positions)
    return PoseGraph(positions, np.concatenate(seg_of), names, succ, first[start])
