"""Scenario geometry + current abstraction -> the backend-neutral model.

The model (probe style, as in the paper): the state is the pose id; the inputs
``ox, oy, oz`` choose a probe voxel ``(vx, vy, vz) = centre voxel + offset`` at
Max-res; ``reach`` says whether the inflated sphere at this pose touches that
voxel (see :mod:`geometry`); ``solid`` looks the voxel up in the abstraction
through an environment encoding. The invariant ``no_collision`` is
``!(reach & inside & solid)``. A counterexample thus names the pose and, through
(vx, vy, vz), the abstract leaf that was hit. The behaviour part of the model
never changes between iterations; only ``solid`` does.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, TypeVar

import numpy as np

from .abstraction import Abstraction, Leaf
from .geometry import Stencil
from .hookspecs import hookimpl
from .model import (FALSE, Case, Const, Expr, IntType, Lookup, Model, Not, Type, Var, conj, disj)
from .motion import PoseGraph
from .touched import TouchedRows

VX, VY, VZ = Var("vx"), Var("vy"), Var("vz")
T = TypeVar("T")


@dataclass
class AbstractionView:
    """What an encoding may read: the abstraction and the swept envelope (Max-res voxels)."""

    abstraction: Abstraction
    envelope: np.ndarray  # (m, 3) int, unique Max-res voxels some pose may touch
    _leaves: list[Leaf] | None = None

    @property
    def max_res(self) -> int:
        return self.abstraction.max_res

    def envelope_leaves(self) -> list[Leaf]:
        """The leaves the envelope meets (computed once per view: the view is per iteration)."""
        if self._leaves is None:
            self._leaves = self.abstraction.leaves_of(self.envelope)
        return self._leaves


def box_condition(lo: tuple[int, ...], hi: tuple[int, ...]) -> Expr:
    """vx, vy, vz within the Max-res index box [lo, hi] (inclusive)."""
    parts = []
    for v, a, b in zip((VX, VY, VZ), lo, hi, strict=True):
        parts += [v.ge(int(a)), v.le(int(b))]
    return conj(parts)


def leaf_box(leaf: Leaf, max_res: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    s = max_res // leaf.res
    lo = tuple(i * s for i in leaf.index)
    return lo, tuple(i + s - 1 for i in lo)


class Encoding:
    """Turns the abstraction into the ``solid`` predicate over (vx, vy, vz)."""

    name: ClassVar[str]
    description: ClassVar[str] = ""

    def solid(self, view: AbstractionView) -> Expr:
        raise NotImplementedError


class FlatEncoding(Encoding):
    name = "flat"
    description = "every leaf of the abstraction listed in one case (the paper's style; large)"

    def solid(self, view: AbstractionView) -> Expr:
        a = view.abstraction
        branches = []
        for r, idx in a.leaves_by_level():
            vals = a.pyramid[r][idx[:, 0], idx[:, 1], idx[:, 2]]
            for row, val in zip(idx, vals, strict=True):
                lo, hi = leaf_box(Leaf(r, tuple(row)), a.max_res)
                branches.append((box_condition(lo, hi), Const(bool(val))))
        return Case(tuple(branches), FALSE)


class BoxesEncoding(Encoding):
    name = "boxes"
    description = "the SOLID leaves the swept envelope touches, as a disjunction of index boxes"

    def solid(self, view: AbstractionView) -> Expr:
        a = view.abstraction
        boxes = [leaf_box(leaf, a.max_res) for leaf in view.envelope_leaves() if a.value(leaf)]
        return disj([box_condition(lo, hi) for lo, hi in _merge_z(boxes)])


def _merge_z(boxes: list[tuple[tuple[int, ...], tuple[int, ...]]]) -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
    """Join boxes with the same x/y extent that touch along z (same union, fewer terms)."""
    boxes = sorted(boxes, key=lambda b: (b[0][0], b[1][0], b[0][1], b[1][1], b[0][2]))
    out: list[tuple[tuple[int, ...], tuple[int, ...]]] = []
    for lo, hi in boxes:
        if out:
            plo, phi = out[-1]
            if plo[:2] == lo[:2] and phi[:2] == hi[:2] and phi[2] + 1 == lo[2]:
                out[-1] = (plo, hi)
                continue
        out.append((lo, hi))
    return out


class TableEncoding(Encoding):
    name = "table"
    description = "a dense lookup table of leaf values over the envelope's bounding box (fast explicitly)"

    def solid(self, view: AbstractionView) -> Expr:
        env = view.envelope
        if not len(env):
            return FALSE
        lo, hi = env.min(axis=0), env.max(axis=0)
        n = hi - lo + 1
        axes = [np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)]
        g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        vals = view.abstraction.leaf_values_at(g).astype(np.int64)
        if not vals.any():
            return FALSE
        index = (VX - int(lo[0])) * int(n[1] * n[2]) + (VY - int(lo[1])) * int(n[2]) + (VZ - int(lo[2]))
        inside_box = box_condition(tuple(lo), tuple(hi))
        return conj([inside_box, Lookup(tuple(vals.tolist()), index, 0).eq(1)])


class TouchedEncoding(Encoding):
    """Per sphere and pose, the list of SOLID leaves its inflated sphere touches (exactly: the distance from the
    centre to the leaf's box at most the inflated radius, up to EXACT_SLACK, as an exact row of the stencil).

    The model has no probe offsets: its input is an index into the pose's list, so its size
    grows with the SOLID leaves near the motion, not with the sphere's size in voxels ((2R+1)^3 probes). A list
    entry names a Max voxel of the leaf the sphere touches (the one nearest its centre), which is what the
    counterexample reports. The lists are kept between checks and updated where a refinement changed them
    (:mod:`.touched`)."""

    name = "touched"
    description = "per sphere and pose, the SOLID leaves it touches, as lists (size independent of the radius)"
    layout: ClassVar[str] = "rows"

    def __init__(self) -> None:
        self._rows = TouchedRows()

    def rows(self, stencil: Stencil, abstraction: Abstraction
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(first (P,), count (P,), voxel (E, 3), sphere (E,)) of the per-pose lists (:class:`TouchedRows`)."""
        return self._rows.rows(stencil, abstraction)

    def leaves_listed(self) -> int:
        """Distinct (leaf resolution, voxel) entries of the last lists (what ``leaves_listed`` reports)."""
        return self._rows.leaves_listed()


@hookimpl
def register_encodings(register):
    for cls in (FlatEncoding, BoxesEncoding, TableEncoding, TouchedEncoding):
        register(cls)


def _kept(graph: PoseGraph, name: str, make: Callable[[PoseGraph], T]) -> T:
    """``make(graph)``, kept on the graph until its version changes (the loop builds a model per check; the
    behaviour changes only by motion refinement). On the graph itself: a copy starts without it."""
    kept = getattr(graph, name, None)
    if kept is None or kept[0] != graph.version:
        kept = (graph.version, make(graph))
        setattr(graph, name, kept)
    return kept[1]


def successor_expr(graph: PoseGraph) -> tuple[Expr, ...]:
    """next(pose) as one option per branch index (the choice is nondeterministic), kept per graph version."""
    return _kept(graph, "_next_kept", _successor_expr)


def _successor_expr(graph: PoseGraph) -> tuple[Expr, ...]:
    pose = Var("pose")
    fan = max(len(s) for s in graph.successors)
    special = [(p, s) for p, s in enumerate(graph.successors) if s != (p + 1,)]
    opts = []
    for j in range(fan):
        branches = tuple((pose.eq(p), Const(int(s[min(j, len(s) - 1)]))) for p, s in special)
        opts.append(Case(branches, pose + 1) if branches else pose + 1)
    return tuple(dict.fromkeys(opts))  # identical options are one choice


def transitions(graph: PoseGraph) -> tuple[dict[str, Type], dict, dict, dict[str, Expr], dict[str, Type]]:
    """(state, init, next, defines, inputs) of the behaviour: the pose, and the graph's variables if it has any.

    Without variables ``next(pose)`` is a nondeterministic choice among the successors (:func:`successor_expr`).
    With variables a step's pose and its updates must be one choice, so an input ``br`` picks the step and
    ``sel`` is the step taken: ``br`` if its guard holds, else the first step whose guard holds (some step's
    does: a tick always ends), so over all ``br`` exactly the allowed steps are taken (PoseGraph.moves)."""
    if not graph.variables:
        return ({"pose": IntType(0, graph.n_poses - 1)}, {"pose": (Const(int(graph.start)),)},
                {"pose": successor_expr(graph)}, {}, {})
    return _kept(graph, "_guarded_kept", _guarded_transitions)


def _guarded_transitions(graph: PoseGraph) -> tuple[dict[str, Type], dict, dict, dict[str, Expr], dict[str, Type]]:
    state: dict[str, Type] = {"pose": IntType(0, graph.n_poses - 1)}
    init: dict = {"pose": (Const(int(graph.start)),)}
    pose, sel = Var("pose"), Var("sel")

    def holds(p: int, j: int) -> Expr:
        g = graph.guards.get((p, j))
        if g is None:
            return Const(True)
        return disj([conj([Var(x).eq(v) for x, v in alt]) for alt in g])

    fan = max(len(su) for su in graph.successors)
    choose = []
    for p in sorted({p for p, _ in graph.guards}):
        k = len(graph.successors[p])
        picked = [(conj([Var("br").eq(j), holds(p, j)]), Const(j)) for j in range(k)]
        first = [(holds(p, j), Const(j)) for j in range(k)]
        choose.append((pose.eq(p), Case(tuple(picked + first), Const(0))))
    defines: dict[str, Expr] = {"sel": Case(tuple(choose), Var("br")) if choose else Var("br")}
    special = []
    for p, su in enumerate(graph.successors):
        if su == (p + 1,):
            continue
        to: Expr = Const(int(su[-1]))
        if len(su) > 1:
            to = Case(tuple((sel.eq(j), Const(int(q))) for j, q in enumerate(su[:-1])), to)
        special.append((pose.eq(p), to))
    nxt: dict = {"pose": (Case(tuple(special), pose + 1) if special else pose + 1,)}
    sets: dict[str, list[tuple[Expr, Expr]]] = {x: [] for x in graph.variables}
    for (p, j), upd in sorted(graph.updates.items()):
        # sel past the last step (br over a wider fan) takes the last, as next(pose) does
        taken = sel.eq(j) if j < len(graph.successors[p]) - 1 else sel.ge(j)
        for x, v in upd:
            sets[x].append((conj([pose.eq(p), taken]), Const(int(v))))
    for x, n in graph.variables.items():
        state[x] = IntType(0, n - 1)
        init[x] = (Const(int(graph.initial[x])),)
        nxt[x] = (Case(tuple(sets[x]), Var(x)) if sets[x] else Var(x),)
    inputs: dict[str, Type] = {"br": IntType(0, fan - 1)}
    return state, init, nxt, defines, inputs


def build_model(graph: PoseGraph, stencil: Stencil, view: AbstractionView, encoding: Encoding,
                name: str = "voxcegar") -> Model:
    """The collision model of ``graph`` against the abstraction in ``view``."""
    P, R, Q, M, S = graph.n_poses, stencil.probe_reach, stencil.q, stencil.max_res, stencil.n_spheres
    if stencil.n_poses != P:
        raise ValueError(f"stencil has {stencil.n_poses} poses, the graph {P}")
    if getattr(encoding, "layout", "probe") == "rows":
        return build_rows_model(graph, stencil, view, encoding, name)
    pose = Var("pose")
    # one sphere: tables by pose; several: the input `sph` picks the sphere, tables by sph * P + pose
    row = pose if S == 1 else Var("sph") * P + pose
    defines: dict[str, Expr] = {}
    for ax, a in enumerate("xyz"):
        cv = stencil.centre_voxel[:, :, ax].ravel()
        defines[f"c{a}"] = Lookup(tuple(int(v) for v in cv), row, int(cv[0]))
        defines[f"f{a}"] = Lookup(tuple(int(v) for v in stencil.subcell[:, :, ax].ravel()), row, 0)
        defines[f"v{a}"] = Var(f"c{a}") + Var(f"o{a}")
        gidx = (Var(f"o{a}") + R) * Q + Var(f"f{a}")
        defines[f"g{a}"] = Lookup(tuple(int(v) for v in stencil.gap2), gidx, 0)
    thr = stencil.threshold.ravel()
    threshold: Expr = Const(int(thr[0])) if (thr == thr[0]).all() else \
        Lookup(tuple(int(t) for t in thr), row, int(thr.max()))
    loose = (Var("gx") + Var("gy") + Var("gz")).le(threshold)
    if stencil.exact:
        # rows made exact (docs/geometry.md): per (ox, oy) the interval of oz the inflated sphere meets
        rows = sorted(stencil.exact)
        k = (2 * R + 1) ** 2
        erow = np.full(S * P, -1, dtype=np.int64)
        for e, (s, p) in enumerate(rows):
            erow[s * P + p] = e
        zlo = np.concatenate([stencil.exact[r][0].ravel() for r in rows])
        zhi = np.concatenate([stencil.exact[r][1].ravel() for r in rows])
        defines["erow"] = Lookup(tuple(int(v) for v in erow), row, -1)
        zidx = Var("erow") * k + (Var("ox") + R) * (2 * R + 1) + (Var("oy") + R)
        defines["zlo"] = Lookup(tuple(int(v) for v in zlo), zidx, R + 1)
        defines["zhi"] = Lookup(tuple(int(v) for v in zhi), zidx, -R - 1)
        exact = conj([Var("oz").ge(Var("zlo")), Var("oz").le(Var("zhi"))])
        defines["reach"] = Case(((Var("erow").ge(0), exact),), loose)
    else:
        defines["reach"] = loose
    defines["inside"] = conj([c for v in (VX, VY, VZ) for c in (v.ge(0), v.le(M - 1))])
    defines["solid"] = encoding.solid(view)
    defines["hit"] = conj([Var("reach"), Var("inside"), Var("solid")])
    state, init, nxt, tdefs, tinputs = transitions(graph)
    model = Model(
        name=name,
        state=state,
        inputs={**{f"o{a}": IntType(-R, R) for a in "xyz"}, **({"sph": IntType(0, S - 1)} if S > 1 else {}),
                **tinputs},
        defines={**tdefs, **defines},
        init=init,
        next=nxt,
        invariants={"no_collision": Not(Var("hit"))},
        meta={"kind": "voxcegar.collision", "pose_var": "pose", "probe_voxel": ("vx", "vy", "vz"),
              "sphere_input": "sph" if S > 1 else None,
              "max_res": M, "encoding": encoding.name},
    )
    return model.validate()


def build_rows_model(graph: PoseGraph, stencil: Stencil, view: AbstractionView, encoding: Encoding,
                     name: str = "voxcegar") -> Model:
    """The collision model with per-pose lists of touched SOLID leaves (:class:`TouchedEncoding`):

    state pose; input k; hit := k < count(pose); (vx, vy, vz) := the k-th entry's Max voxel and sph := its
    sphere. The lists of every sphere at a pose are one list, so the tables have a row per pose, not per
    sphere and pose (an arm has dozens of spheres), and k ranges over the longest pose list, not spheres x the
    longest row. A counterexample names pose, sphere and voxel, hence the leaf."""
    S, M = stencil.n_spheres, stencil.max_res
    first, count, vox, esph = encoding.rows(stencil, view.abstraction)  # type: ignore[attr-defined]
    K = max(1, int(count.max()) if len(count) else 1)
    pose = Var("pose")
    defines: dict[str, Expr] = {
        "first": Lookup(first, pose, 0),
        "count": Lookup(count, pose, 0),
        "entry": Var("first") + Var("k"),
    }
    for ax, a in enumerate("xyz"):
        col = vox[:, ax] if len(vox) else np.zeros(1, dtype=np.int64)
        defines[f"v{a}"] = Lookup(col, Var("entry"), 0)
    if S > 1:
        defines["sph"] = Lookup(esph if len(esph) else np.zeros(1, dtype=np.int64), Var("entry"), 0)
    defines["hit"] = Var("k").lt(Var("count"))
    state, init, nxt, tdefs, tinputs = transitions(graph)
    model = Model(
        name=name,
        state=state,
        inputs={"k": IntType(0, K - 1), **tinputs},
        defines={**tdefs, **defines},
        init=init,
        next=nxt,
        invariants={"no_collision": Not(Var("hit"))},
        meta={"kind": "voxcegar.collision", "pose_var": "pose", "probe_voxel": ("vx", "vy", "vz"),
              "sphere_input": "sph" if S > 1 else None, "max_res": M, "encoding": encoding.name,
              "layout": "rows", "entries": int(len(vox)),
              "leaves_listed": _leaves_listed(encoding, view.abstraction, vox)},
    )
    return model.validate()


def _leaves_listed(encoding: Encoding, abstraction: Abstraction, vox: np.ndarray) -> int:
    """Distinct (leaf resolution, voxel) pairs among the entries: from the encoding when it knows each entry's
    leaf (no lookup of the leaf per entry), else by looking each voxel's leaf up."""
    known = getattr(encoding, "leaves_listed", None)
    if known is not None:
        return int(known())
    M = abstraction.max_res
    return int(len(np.unique(abstraction.leaf_res_of(vox) * (M ** 3) + (vox[:, 0] * M + vox[:, 1]) * M
                             + vox[:, 2]))) if len(vox) else 0
