"""Exact contact of a collision shape (box, cylinder, sphere, mesh) with closed voxel boxes.

UNSAFE needs a witness: a point ``p_shape`` of the shape and a point ``p_box`` of a closed SOLID voxel box
``[lo, hi]`` (world metres) no farther apart than the reach (padding + clearance). Both points are
computed by projecting onto their own set, so each lies in its set up to rounding (``p_box`` exactly: it is
clipped into ``[lo, hi]``), and ``|p_shape - p_box|`` is an upper bound of the true shape-box distance by
construction; a contact it shows is real.

Convex primitives: alternating projections between the shape and the box (Cheney-Goldstein: for two
closed convex sets, one of them bounded, they converge to a closest pair), vectorised over the boxes, each
round also tried further along its step (near-parallel faces make plain alternation crawl), until neither
point moves by more than 1e-13 m or 200 rounds; the tests certify ~1e-9 m by a separating direction. Meshes are their triangles (the surface): per box,
the least over the triangles near it of the alternating projections between triangle and box (the closest
point on a triangle is Ericson's, written as the least of the face projection and the three edges).
A voxel entirely inside a closed mesh is not a surface contact, so it is not found here: that costs
completeness (UNKNOWN instead of UNSAFE), never soundness.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..contact import contact_reach
from ..geometry import nonzero_2d

__all__ = ["ShapeLike", "shape_frame", "project_local", "closest_on_triangles", "shape_box_witness",
           "shape_contact"]

_STEP_TOL = 1e-13   # metres: a round that moves neither point further than this has converged
_ROUNDS = 200       # alternating-projection rounds at most
_REACH = (1.0, 3.0, 15.0, 63.0, 255.0, 1023.0, 4095.0)  # extrapolations tried after each round
_PAIRS = 1 << 16    # (box, triangle) pairs per vectorised batch


class ShapeLike(Protocol):
    """What the robot's collision shape (``voxcegar.core.robot.urdf.Shape``) offers."""

    @property
    def kind(self) -> str: ...           # "box" | "cylinder" | "sphere" | "mesh"
    @property
    def link(self) -> str: ...
    @property
    def origin(self) -> np.ndarray: ...  # (4, 4) the shape's frame in the link frame
    @property
    def size(self) -> tuple[float, ...]: ...  # box (x, y, z) full edges; cylinder (radius, length); sphere (radius,)
    @property
    def vertices(self) -> np.ndarray | None: ...  # mesh: (n, 3) metres, shape frame
    @property
    def faces(self) -> np.ndarray | None: ...     # mesh: (m, 3) int


def shape_frame(shape: ShapeLike, T: np.ndarray | None = None) -> np.ndarray:
    """(4, 4): the shape frame in the world, ``T`` (link -> world, default identity) times ``shape.origin``."""
    o = np.asarray(shape.origin, dtype=float).reshape(4, 4)
    return o if T is None else np.asarray(T, dtype=float).reshape(4, 4) @ o


def project_local(kind: str, size: tuple[float, ...], q: np.ndarray) -> np.ndarray:
    """The closest point of a convex primitive to each point, in the shape frame.

    kind : "box" | "cylinder" | "sphere"; size as in :class:`ShapeLike`; q : (N, 3) metres -> (N, 3) metres.
    Box and cylinder are products of simple sets (interval^3; disc x interval), so the projection is
    per factor: clip, and scale the radial part into the disc.
    """
    if kind == "box":
        half = 0.5 * np.asarray(size, dtype=float)
        return np.clip(q, -half, half)
    if kind == "cylinder":
        rho, half_len = float(size[0]), 0.5 * float(size[1])
        r = np.hypot(q[:, 0], q[:, 1])
        s = np.where(r > rho, rho / np.where(r > 0, r, 1.0), 1.0)
        return np.stack([q[:, 0] * s, q[:, 1] * s, np.clip(q[:, 2], -half_len, half_len)], axis=1)
    if kind == "sphere":
        rho = float(size[0])
        r = np.linalg.norm(q, axis=1)
        s = np.where(r > rho, rho / np.where(r > 0, r, 1.0), 1.0)
        return q * s[:, None]
    raise ValueError(f"shape kind {kind!r}: no convex projection (use box, cylinder or sphere)")


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The closest point of each closed triangle (a, b, c) to p (Ericson's ClosestPtPointTriangle).

    p, a, b, c : (N, 3) metres -> (N, 3) metres. Written as the nearest of the projection onto the plane
    (kept only when its barycentric coordinates are all >= 0) and the closest points of the three edges,
    so degenerate triangles (segments, points) need no special case; every candidate is a convex
    combination of the vertices, hence in the triangle up to rounding.
    """
    best = None
    best_d = None
    for u, v in ((a, b), (b, c), (c, a)):
        e = v - u
        ee = np.einsum("ij,ij->i", e, e)
        t = np.clip(np.einsum("ij,ij->i", p - u, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
        x = u + t[:, None] * e
        d = np.einsum("ij,ij->i", p - x, p - x)
        if best is None or best_d is None:
            best, best_d = x, d
        else:
            closer = d < best_d
            best = np.where(closer[:, None], x, best)
            best_d = np.where(closer, d, best_d)
    assert best is not None and best_d is not None
    # interior of the face: barycentric coordinates by the normal equations of (b - a, c - a)
    ab, ac, ap = b - a, c - a, p - a
    d00 = np.einsum("ij,ij->i", ab, ab)
    d01 = np.einsum("ij,ij->i", ab, ac)
    d11 = np.einsum("ij,ij->i", ac, ac)
    d20 = np.einsum("ij,ij->i", ap, ab)
    d21 = np.einsum("ij,ij->i", ap, ac)
    den = d00 * d11 - d01 * d01
    ok = den > 1e-30 * np.maximum(d00 * d11, 1e-300)
    den = np.where(ok, den, 1.0)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    inside = ok & (v >= 0) & (w >= 0) & (v + w <= 1)
    if inside.any():
        x = a + v[:, None] * ab + w[:, None] * ac
        d = np.einsum("ij,ij->i", p - x, p - x)
        closer = inside & (d < best_d)
        best = np.where(closer[:, None], x, best)
    return best


def _alternate(proj_shape, lo: np.ndarray, hi: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Alternating projections between convex sets (``proj_shape(p, rows)``: the projection of points
    p (k, 3) onto the sets of those rows) and the boxes.

    lo, hi, start : (N, 3) metres (start: any point per row) -> (p_shape, p_box) (N, 3) each, with
    p_box in [lo, hi] exactly and p_shape = proj_shape(p_box). Near-parallel faces make plain alternation
    crawl (linear rate, ratio near 1), so after each round the box point is also tried further along
    the round's step (clipped into the box; x2 ... x4096) and the best is kept: the distance only falls,
    every candidate stays in its set. A row stops when a plain round moves neither point more than
    _STEP_TOL, or after _ROUNDS rounds.
    """
    rows = np.arange(len(lo))
    b = np.clip(proj_shape(start, rows), lo, hi)
    s = proj_shape(b, rows)
    f = np.einsum("ij,ij->i", s - b, s - b)
    live = np.ones(len(lo), dtype=bool)
    for _ in range(_ROUNDS):
        idx = np.flatnonzero(live)
        if not len(idx):
            break
        li, hi_ = lo[idx], hi[idx]
        b2 = np.clip(s[idx], li, hi_)
        s2 = proj_shape(b2, idx)
        f2 = np.einsum("ij,ij->i", s2 - b2, s2 - b2)
        moved = np.maximum(np.abs(s2 - s[idx]).max(axis=1), np.abs(b2 - b[idx]).max(axis=1))
        step = b2 - b[idx]
        for lam in _REACH:
            bc = np.clip(b2 + lam * step, li, hi_)
            sc = proj_shape(bc, idx)
            fc = np.einsum("ij,ij->i", sc - bc, sc - bc)
            better = fc < f2
            b2[better], s2[better], f2[better] = bc[better], sc[better], fc[better]
        ok = f2 <= f[idx]
        j = idx[ok]
        b[j], s[j], f[j] = b2[ok], s2[ok], f2[ok]
        live[idx[(moved <= _STEP_TOL) | (f2 == 0) | ~ok]] = False
    return s, b


def _boxes(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(lo, dtype=float).reshape(-1, 3)
    hi = np.asarray(hi, dtype=float).reshape(-1, 3)
    if lo.shape != hi.shape:
        raise ValueError(f"lo and hi must have the same shape, got {lo.shape} and {hi.shape}")
    if np.any(hi < lo):
        raise ValueError("every box needs lo <= hi")
    return lo, hi


def _convex_witness(shape: ShapeLike, F: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    R, t = F[:3, :3], F[:3, 3]

    def proj(p: np.ndarray, _rows: np.ndarray) -> np.ndarray:
        # world -> shape frame (R orthonormal), project there, back to the world
        return project_local(shape.kind, tuple(shape.size), (p - t) @ R) @ R.T + t

    # start from the box point nearest the shape's centre: one round from the answer for a far box
    s, b = _alternate(proj, lo, hi, np.clip(np.broadcast_to(t, lo.shape), lo, hi))
    return s, b


def _mesh_witness(shape: ShapeLike, F: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    if shape.vertices is None or shape.faces is None:
        raise ValueError("a mesh shape needs vertices and faces")
    v = np.asarray(shape.vertices, dtype=float).reshape(-1, 3) @ F[:3, :3].T + F[:3, 3]
    tri = v[np.asarray(shape.faces, dtype=np.int64).reshape(-1, 3)]        # (F, 3, 3) world
    if not len(tri):
        raise ValueError("a mesh shape needs at least one triangle")
    tlo, thi = tri.min(axis=1), tri.max(axis=1)
    n = len(lo)
    # per (box, triangle): the distance of their bounding boxes, a lower bound of theirs
    gap = np.maximum(0.0, np.maximum(tlo[None] - hi[:, None], lo[:, None] - thi[None]))
    lower = np.sqrt(np.einsum("ntk,ntk->nt", gap, gap))                   # (N, F)
    dist = np.full(n, np.inf)
    ps, pb = np.zeros((n, 3)), np.zeros((n, 3))

    def run(rows: np.ndarray, tris: np.ndarray) -> None:
        for k in range(0, len(rows), _PAIRS):
            r, ti = rows[k:k + _PAIRS], tris[k:k + _PAIRS]
            a, b_, c = tri[ti, 0], tri[ti, 1], tri[ti, 2]
            s, bx = _alternate(lambda p, i, a=a, b_=b_, c=c: closest_on_triangles(p, a[i], b_[i], c[i]),
                               lo[r], hi[r], 0.5 * (lo[r] + hi[r]))
            d = np.linalg.norm(s - bx, axis=1)
            # the least per box (np.minimum.at keeps ties; then the first row that reaches it)
            order = np.lexsort((d, r))
            first = np.ones(len(order), dtype=bool)
            first[1:] = r[order][1:] != r[order][:-1]
            sel = order[first]
            better = d[sel] < dist[r[sel]]
            rr = r[sel][better]
            dist[rr], ps[rr], pb[rr] = d[sel][better], s[sel][better], bx[sel][better]

    rows = np.arange(n)
    run(rows, np.argmin(lower, axis=1))                                     # an upper bound per box
    rows, tris = nonzero_2d(lower <= dist[:, None])
    run(rows, tris)
    return ps, pb


def separation_along(shape: ShapeLike, T: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                     u: np.ndarray) -> np.ndarray:
    """(N,) metres: a lower bound of the distance between the solid convex shape (box, cylinder or sphere,
    placed by ``T``) and each closed box [lo, hi] (N, 3): the gap along the unit direction u (N, 3) between
    the shape's support and the box's, min over the box of u.y - max over the shape of u.x (a hyperplane
    normal to u separates them by that much, for any u; along the witness direction it is the distance once
    the witnesses have converged). Negative: no separation shown along u."""
    lo, hi = _boxes(lo, hi)
    F = shape_frame(shape, T)
    R, c = F[:3, :3], F[:3, 3]
    u = np.asarray(u, dtype=float).reshape(-1, 3)
    ul = u @ R                                   # (N, 3) u in the shape frame
    if shape.kind == "box":
        reach = np.abs(ul) @ (0.5 * np.asarray(shape.size, dtype=float))
    elif shape.kind == "cylinder":
        rho, half_len = float(shape.size[0]), 0.5 * float(shape.size[1])
        reach = half_len * np.abs(ul[:, 2]) + rho * np.hypot(ul[:, 0], ul[:, 1])
    elif shape.kind == "sphere":
        reach = float(shape.size[0]) * np.linalg.norm(ul, axis=1)
    else:
        raise ValueError(f"shape kind {shape.kind!r}: no support function (use box, cylinder or sphere)")
    box_low = np.minimum(u * lo, u * hi).sum(axis=1)   # min over the box of u.y
    return box_low - (u @ c + reach)


def shape_box_witness(shape: ShapeLike, T: np.ndarray, lo: np.ndarray,
                      hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A closest pair between the shape (placed by ``T``) and each closed box, with its distance.

    shape : see :class:`ShapeLike`; T : (4, 4) link -> world; lo, hi : (N, 3) world metres.
    Returns (dist (N,) metres, p_shape (N, 3), p_box (N, 3)): p_shape is in the shape up to rounding
    (for a mesh: on a triangle), p_box in [lo, hi] exactly, dist = |p_shape - p_box| >= the true
    distance (0 when they meet). For the convex kinds it is the true distance up to ~1e-9 m (the
    convergence of the alternating projections); for a mesh, the distance to its surface.
    """
    lo, hi = _boxes(lo, hi)
    if not len(lo):
        return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
    F = shape_frame(shape, T)
    if shape.kind in ("box", "cylinder", "sphere"):
        s, b = _convex_witness(shape, F, lo, hi)
    elif shape.kind == "mesh":
        s, b = _mesh_witness(shape, F, lo, hi)
    else:
        raise ValueError(f"shape kind {shape.kind!r}: must be box, cylinder, sphere or mesh")
    return np.linalg.norm(s - b, axis=1), s, b


def shape_contact(shape: ShapeLike, T: np.ndarray, lo: np.ndarray, hi: np.ndarray, reach: float) -> int:
    """The lowest index of a box within ``reach`` (metres, padding + clearance) of the shape, or -1.

    Within means a witness distance of at most ``contact_reach(reach)`` (reach + FLOAT_TOL (1 + reach)),
    so an exact tangent counts; the witness points make it checkable (:func:`shape_box_witness`).
    """
    dist, _, _ = shape_box_witness(shape, T, lo, hi)
    hit = np.flatnonzero(dist <= contact_reach(reach))
    return int(hit[0]) if len(hit) else -1
