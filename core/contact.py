"""Exact contact: the distance from a sphere centre's straight motion to closed voxel boxes.

The robot is spheres whose centres move on straight lines between consecutive poses. A sphere of
radius ``r`` touches a closed box along the step ``a -> b`` iff the distance from the segment
``[a, b]`` to the box is at most ``r``. That distance has a closed form (``docs/geometry.md``):

``f(t) = dist(a + t (b - a), box)^2`` is a sum over the axes of ``max(0, lo - x(t), x(t) - hi)^2``,
a convex piecewise quadratic in ``t``; its pieces end where ``x_i(t)`` crosses ``lo_i`` or ``hi_i``
(at most six breakpoints). On each piece ``f`` is one quadratic whose minimiser is explicit, so the
minimum over ``[0, 1]`` is the least of ``f`` at the breakpoints, the end points and the clipped
piece minimisers. Every value is computed in float64: the result is exact up to rounding, about
1e-15 relative to the coordinates (metres), which the module states as ``FLOAT_TOL``.

The first contact along a step, the least ``t`` with ``f(t) <= r^2``, lies before the minimiser
(``f`` is convex, so it falls until there); it is found by bisection to 2^-52.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from collections.abc import Sequence
from typing import Any

import numpy as np

from .geometry import argwhere_3d

#: the stated tolerance of the float64 computation: a distance within FLOAT_TOL * (1 + reach) metres of
#: the reach (radius + clearance) counts as contact, so an exact tangent is not lost to rounding
FLOAT_TOL = 1e-12


def contact_reach(reach: float) -> float:
    """The largest distance (metres) that counts as a contact for ``reach`` = radius + clearance."""
    return float(reach) + FLOAT_TOL * (1.0 + abs(float(reach)))


def point_box_distance(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance from points to closed boxes, broadcasting.

    p : (..., 3) metres; lo, hi : (..., 3) metres, the boxes' corners -> (...,) metres.
    """
    gap = np.maximum(0.0, np.maximum(lo - p, p - hi))
    return np.sqrt(np.sum(gap * gap, axis=-1))


def boxes_within(p: np.ndarray, radius: np.ndarray, lo: np.ndarray, size: float,
                 tree: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (point i, cube j) among which is every cube [lo_j, lo_j + size] within ``radius[i]`` of ``p[i]``
    (its centre is then within radius + half the diagonal; the search adds a margin far above the rounding).

    p : (k, 3) metres; radius : (k,) metres; lo : (n, 3) metres; ``tree``: a cKDTree of the cube centres,
    if made already -> (i (m,), j (m,)) int, by point, each point's cubes in increasing index."""
    from scipy.spatial import cKDTree
    p = np.asarray(p, dtype=float).reshape(-1, 3)
    if tree is None:
        tree = cKDTree(lo + 0.5 * size)
    r = np.asarray(radius, dtype=float) + 0.5 * np.sqrt(3.0) * size
    lists = tree.query_ball_point(p, r + 1e-9 * (1.0 + np.abs(r)), return_sorted=True)
    counts = np.fromiter(map(len, lists), dtype=np.int64, count=len(p))
    ia = np.repeat(np.arange(len(p)), counts)
    ib = np.fromiter(itertools.chain.from_iterable(lists), dtype=np.int64, count=int(counts.sum()))
    return ia, ib


def nearest_bounds(p: np.ndarray, lo: np.ndarray, size: float, tree: Any) -> tuple[np.ndarray, np.ndarray]:
    """Cheap bounds on each point's least distance to the cubes (what :func:`nearest_boxes` gives): (lower (k,),
    upper (k,)) metres, the nearest centre's distance less half the diagonal (and a margin above the rounding),
    and the distance to that centre's cube. ``tree``: a cKDTree of the cube centres."""
    dc, j = tree.query(np.asarray(p, dtype=float).reshape(-1, 3))
    upper = point_box_distance(p, lo[j], lo[j] + size)
    return np.maximum(0.0, dc - 0.5 * np.sqrt(3.0) * size - 1e-9 * (1.0 + dc)), upper


def nearest_boxes(p: np.ndarray, lo: np.ndarray, size: float, tree: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Each point's least distance to the closed cubes [lo, lo + size], and the first cube (lowest index) at it:
    what an argmin over the dense (k, n) distances gives, from a k-d tree of the cube centres.

    p : (k, 3) metres; lo : (n, 3) metres, n > 0; size metres -> (distance (k,) metres, cube index (k,)).
    A cube no farther than the cube of the nearest centre (at most its centre distance dc) is within dc, so
    only :func:`boxes_within` dc are measured, by :func:`point_box_distance` as the dense way does."""
    from scipy.spatial import cKDTree
    p = np.asarray(p, dtype=float).reshape(-1, 3)
    if tree is None:
        tree = cKDTree(lo + 0.5 * size)
    dc, _ = tree.query(p)
    ia, ib = boxes_within(p, dc, lo, size, tree)
    d = point_box_distance(p[ia], lo[ib], lo[ib] + size)
    order = np.lexsort((ib, d, ia))                    # per point: the least distance, then the lowest index
    first = order[np.searchsorted(ia, np.arange(len(p)))]
    return d[first], ib[first]


def least_within(p: np.ndarray, radius: np.ndarray, lo: np.ndarray, size: float, offset: np.ndarray,
                 per_box: bool = False, tree: Any = None) -> np.ndarray:
    """min over pairs of ``point_box_distance - offset[i]``, per point (k,) or per cube (n,) with ``per_box``,
    exact wherever some cube is within ``radius[i]`` of point i that attains it; inf, or a value above
    that reach, elsewhere (only :func:`boxes_within` pairs are measured). The dense minimum's numbers."""
    ia, ib = boxes_within(p, radius, lo, size, tree)
    out = np.full(len(lo) if per_box else len(p), np.inf)
    if len(ia):
        v = point_box_distance(p[ia], lo[ib], lo[ib] + size) - np.asarray(offset, dtype=float)[ia]
        np.minimum.at(out, ib if per_box else ia, v)
    return out


def _sq_dist_at(a: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray, t: np.ndarray) -> np.ndarray:
    """f(t) for boxes (N, 3) and parameters t (N, k) -> (N, k)."""
    x = a[None, None, :] + t[..., None] * d[None, None, :]
    gap = np.maximum(0.0, np.maximum(lo[:, None, :] - x, x - hi[:, None, :]))
    return np.sum(gap * gap, axis=-1)


def segment_box_distance(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, lo: np.ndarray,
                         hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least distance from the segment ``[a, b]`` to each closed box, and where along it.

    a, b : (3,) metres; lo, hi : (N, 3) metres -> (distance (N,) metres, t (N,) in [0, 1]).
    A zero-length segment is a point (t = 0).
    """
    a_ = np.asarray(a, dtype=float)
    d = np.asarray(b, dtype=float) - a_
    lo = np.asarray(lo, dtype=float).reshape(-1, 3)
    hi = np.asarray(hi, dtype=float).reshape(-1, 3)
    n = len(lo)
    if n == 0:
        return np.zeros(0), np.zeros(0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # inf/nan: no crossing, dropped below
        brk = np.concatenate([(lo - a_) / d, (hi - a_) / d], axis=1)          # (N, 6)
    brk = np.where(np.isfinite(brk), np.clip(brk, 0.0, 1.0), 0.0)
    knots = np.sort(np.concatenate([np.zeros((n, 1)), np.ones((n, 1)), brk], axis=1), axis=1)  # (N, 8)
    t0, t1 = knots[:, :-1], knots[:, 1:]                                    # (N, 7) pieces
    mid = 0.5 * (t0 + t1)
    x = a_[None, None, :] + mid[..., None] * d[None, None, :]                 # (N, 7, 3)
    below = x < lo[:, None, :]
    above = x > hi[:, None, :]
    # on a_ piece, f(t) = sum over active axes of (t d_i - e_i)^2, e_i the crossed face minus a_i
    e = np.where(below, lo[:, None, :] - a_, np.where(above, hi[:, None, :] - a_, 0.0))
    act = below | above
    dd = np.where(act, d * d, 0.0).sum(axis=-1)
    de = np.where(act, d * e, 0.0).sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = np.where(dd > 0, de / dd, t0)
    ts = np.clip(ts, t0, t1)
    cand = np.concatenate([knots, ts], axis=1)                              # (N, 15)
    f = _sq_dist_at(a_, d, lo, hi, cand)
    k = np.argmin(f, axis=1)
    rows = np.arange(n)
    return np.sqrt(f[rows, k]), cand[rows, k]


def first_contact_t(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, lo: np.ndarray,
                    hi: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """For each box: the least t in [0, 1] where the segment comes within ``radius`` (up to
    FLOAT_TOL, see :func:`contact_reach`; NaN if never), and the least distance along the segment.

    a, b : (3,) metres; lo, hi : (N, 3); radius metres -> (t (N,), distance (N,) metres).
    """
    a_ = np.asarray(a, dtype=float)
    d = np.asarray(b, dtype=float) - a_
    dist, tmin = segment_box_distance(a_, b, lo, hi)
    r2 = contact_reach(radius) ** 2
    t = np.full(len(dist), np.nan)
    hit = dist * dist <= r2
    if not hit.any():
        return t, dist
    lo_h, hi_h = np.asarray(lo, float).reshape(-1, 3)[hit], np.asarray(hi, float).reshape(-1, 3)[hit]
    left = np.zeros(int(hit.sum()))
    right = tmin[hit].copy()
    at0 = _sq_dist_at(a_, d, lo_h, hi_h, left[:, None])[:, 0] <= r2
    # invariant: f(right) <= r^2 and f(left) > r^2 (unless already in contact at t = 0)
    for _ in range(60):
        m = 0.5 * (left + right)
        inside = _sq_dist_at(a_, d, lo_h, hi_h, m[:, None])[:, 0] <= r2
        right = np.where(inside, m, right)
        left = np.where(inside, left, m)
    t[hit] = np.where(at0, 0.0, right)
    return t, dist


@dataclass
class Contact:
    """The first contact of a run: where the sphere's centre is when it first touches a SOLID voxel.

    step       : index into the run's steps of the pose the motion is heading to (0: the initial pose)
    fraction   : 0..1 along the step from the previous pose (0 when step is 0)
    position   : (3,) metres, the sphere centre at first contact
    voxel      : the contacted Max-res voxel (index)
    distance   : metres, the least exact distance from the sphere's surface to that voxel along the step
                 (<= the clearance; negative when the sphere goes into the voxel)
    penetration: metres, radius + clearance minus the least exact centre-to-voxel distance (>= 0)
    sphere     : which of the robot's spheres (for an arm: of the link's cover, -1 when not a sphere)
    part       : what touches, for an arm: the link (or payload) name; None for the gripper's spheres
    config     : (D,) the configuration at first contact (an arm's joint values), or None
    """

    step: int
    fraction: float
    position: np.ndarray
    voxel: tuple[int, int, int]
    distance: float
    penetration: float
    sphere: int
    part: str | None = None
    config: np.ndarray | None = None


def solid_voxels_near(occupancy: np.ndarray, translate: np.ndarray, voxel_size: float,
                      lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(n, 3) int: SOLID voxels of ``occupancy`` (M, M, M) whose closed box meets the world box [lo, hi]."""
    m = occupancy.shape[0]
    i0 = np.clip(np.floor((np.asarray(lo) - translate) / voxel_size).astype(np.int64) - 1, 0, m)
    i1 = np.clip(np.floor((np.asarray(hi) - translate) / voxel_size).astype(np.int64) + 2, 0, m)
    if np.any(i1 <= i0):
        return np.zeros((0, 3), dtype=np.int64)
    sub = occupancy[i0[0]:i1[0], i0[1]:i1[1], i0[2]:i1[2]]
    return argwhere_3d(sub).astype(np.int64) + i0


def first_contact(centres: np.ndarray, spheres: Sequence[tuple[Sequence[float], float]], clearance: float,
                  occupancy: np.ndarray, translate: np.ndarray, voxel_size: float,
                  steps: set[int] | None = None) -> Contact | None:
    """The first contact of a run whose pose points (k, 3) metres are ``centres``, or None.

    The run starts at ``centres[0]`` and moves straight to each next one. ``spheres`` are
    (offset (3,) metres, radius metres); the robot translates, so sphere s is at centre + offset_s.
    A contact is a distance from a sphere centre to a closed SOLID voxel box of at most
    radius + clearance; voxels outside the grid are free. ``steps``: search only these steps (k: the step
    into pose k, 0 the start pose), the caller having shown that the others hold no contact.
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 3)
    translate = np.asarray(translate, dtype=float)
    for k in range(len(centres)):
        if steps is not None and k not in steps:
            continue
        a = centres[k - 1] if k > 0 else centres[0]
        b = centres[k]
        best: tuple[float, float, int, tuple[int, int, int], float] | None = None
        for s, (offset, radius) in enumerate(spheres):
            reach = float(radius) + float(clearance)
            pa, pb = a + np.asarray(offset, float), b + np.asarray(offset, float)
            vox = solid_voxels_near(occupancy, translate, voxel_size,
                                    np.minimum(pa, pb) - reach, np.maximum(pa, pb) + reach)
            if not len(vox):
                continue
            lo = translate + vox * voxel_size
            t, dist = first_contact_t(pa, pb, lo, lo + voxel_size, reach)
            ok = np.flatnonzero(~np.isnan(t))
            if not len(ok):
                continue
            # earliest along the step; among those, the voxel nearest the sphere centre there
            tmin = t[ok].min()
            first = ok[t[ok] <= tmin]
            where = pa + tmin * (pb - pa)
            near = point_box_distance(where, lo[first], lo[first] + voxel_size)
            j = int(first[int(np.argmin(near))])
            v3 = (int(vox[j][0]), int(vox[j][1]), int(vox[j][2]))
            cand = (float(tmin), float(near.min()), s, v3, float(dist[j]))
            if best is None or cand[:2] < best[:2]:
                best = cand
        if best is not None:
            tmin, _, s, voxel, dmin = best
            offset, radius = spheres[s]
            pos = a + tmin * (b - a) + np.asarray(offset, float)
            return Contact(step=k, fraction=tmin if k > 0 else 0.0, position=pos, voxel=voxel,  # type: ignore[arg-type]
                           distance=dmin - float(radius), penetration=float(radius) + float(clearance) - dmin,
                           sphere=s)
    return None
