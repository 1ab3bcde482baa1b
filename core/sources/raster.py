"""Conservative rasterisation into a common frame: boxes, placed voxel lattices, axis-aligned bounding boxes.

Two paths, both conservative (every point of the source's obstacle ends in a SOLID voxel):

- **Exact, on the lattice's axes** (the placement is a signed axis permutation: no rotation or multiples of
  90 degrees). Per axis, every source voxel boundary is mapped to the common grid in exact rationals of the
  given floats, so a grid placed on the common lattice is copied voxel for voxel, and one placed off it marks
  every Max voxel whose interior meets a SOLID source voxel. That is enough: a closed source voxel V is the
  closure of its interior; every interior point lies in some closed Max voxel W, which then meets the
  interior, so V lies in the (closed) union of the marked W. Boxes keep the closed-closed rule (a face
  contact counts, as ``grid.rasterize_boxes``).
- **General rotation**: the 8 corners of each placed source voxel (or box) are computed in floats; the
  placed voxel is their convex hull, which lies inside their axis-aligned bounding box; every Max voxel whose
  closed cube meets that box, grown by a float-error bound (``slack``), is SOLID. Rounding can only add
  voxels.

Every dense array is checked against ``grid_memory_limit()`` before it is allocated.
"""

from __future__ import annotations

import math
from fractions import Fraction
from collections.abc import Sequence

import numpy as np

from ..grid import GridError, check_memory
from . import Frame, Place

_U = 2.0 ** -53
_CHUNK = 1 << 18


def slack(frame: Frame, magnitude: float) -> float:
    """A bound, in voxels, on the float error of mapping a placed coordinate of size ``magnitude`` (metres)
    into the frame: a few roundings of the placement and the division, with a wide margin."""
    m = magnitude + float(np.abs(np.asarray(frame.translate)).max()) + frame.size
    return 1e-9 + 64 * _U * m / frame.voxel


def outside(frame: Frame, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Does the world box [lo, hi] (metres) reach outside the frame's cube?"""
    t = np.asarray(frame.translate, dtype=float)
    return bool(np.any(lo < t) or np.any(hi > t + frame.size))


def _pairs(lo: np.ndarray, dims: np.ndarray):
    """Batches (row, index (k, 3)) enumerating, for each row t, the integer boxes lo[t] + [0, dims[t])."""
    counts = np.prod(dims, axis=1)
    cum = np.cumsum(counts)
    total = int(cum[-1]) if len(cum) else 0
    starts = cum - counts
    for a in range(0, total, _CHUNK):
        g = np.arange(a, min(total, a + _CHUNK), dtype=np.int64)
        t = np.searchsorted(cum, g, side="right")
        local = g - starts[t]
        idx = np.empty((len(g), 3), dtype=np.int64)
        for axis in (2, 1, 0):
            n = dims[t, axis]
            idx[:, axis] = lo[t, axis] + local % n
            local //= n
        yield t, idx


def mark_aabbs(out: np.ndarray, frame: Frame, lo: np.ndarray, hi: np.ndarray, eps: float) -> int:
    """Set every voxel whose closed cube meets a closed box [lo[i], hi[i]] (world metres, (N, 3)) grown by
    ``eps`` voxels. Voxels beyond the grid are dropped (the caller has checked the boxes lie inside it).
    Returns the number of (box, voxel) pairs marked."""
    if len(lo) == 0:
        return 0
    n = frame.resolution
    t = np.asarray(frame.translate, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        ulo = (np.asarray(lo, dtype=float) - t) / frame.voxel - eps
        uhi = (np.asarray(hi, dtype=float) - t) / frame.voxel + eps
    if not (np.all(np.isfinite(ulo)) and np.all(np.isfinite(uhi))):
        raise GridError("coordinates overflow in voxel units")
    i0 = np.clip(np.ceil(ulo) - 1, 0, n - 1).astype(np.int64)
    i1 = np.clip(np.floor(uhi), 0, n - 1).astype(np.int64)
    keep = np.all(i1 >= i0, axis=1) & np.all(uhi >= 0, axis=1) & np.all(ulo <= n, axis=1)
    i0, i1 = i0[keep], i1[keep]
    dims = i1 - i0 + 1
    pairs = 0
    for _, idx in _pairs(i0, dims):
        out[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        pairs += len(idx)
    return pairs


def _frac(x: float) -> Fraction:
    return Fraction(float(x))


def mark_box_exact(out: np.ndarray, frame: Frame, lo: Sequence[Fraction], hi: Sequence[Fraction]) -> None:
    """Closed-closed, exact: voxel i meets [lo, hi] iff i + 1 >= u(lo) and i <= u(hi), u(x) = (x - t) / v."""
    n = frame.resolution
    per = Fraction(n) / _frac(frame.size)
    ranges = []
    for a in range(3):
        ta = _frac(frame.translate[a])
        i0 = max(0, math.ceil((lo[a] - ta) * per) - 1)
        i1 = min(n - 1, math.floor((hi[a] - ta) * per))
        if i1 < i0:
            return
        ranges.append((i0, i1))
    (x0, x1), (y0, y1), (z0, z1) = ranges
    out[x0:x1 + 1, y0:y1 + 1, z0:z1 + 1] = True


def _axes(place: Place, what: str) -> tuple:
    """``place.perm`` (a signed axis permutation), for the exact paths; a general rotation has none."""
    if place.perm is None:
        raise ValueError(f"{what}: the placement is a general rotation, not a signed axis permutation")
    return place.perm


def place_box_exact(place: Place, units: float, lo: Sequence[float], hi: Sequence[float]
                    ) -> tuple[list[Fraction], list[Fraction]]:
    """A box (source units) placed by a signed axis permutation, in exact rationals (world metres)."""
    perm = _axes(place, "place_box_exact")
    u = _frac(units)
    wlo, whi = [], []
    for a in range(3):
        s, sign = perm[a]
        ta = _frac(place.translate[a])
        x0, x1 = sign * u * _frac(lo[s]) + ta, sign * u * _frac(hi[s]) + ta
        wlo.append(min(x0, x1))
        whi.append(max(x0, x1))
    return wlo, whi


def box_corners(lo: Sequence[float], hi: Sequence[float]) -> np.ndarray:
    """(8, 3) corners of a box."""
    return np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
                     for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)


def resample_grid(occ: np.ndarray, origin: Sequence[float] | np.ndarray, voxel: float, units: float,
                  place: Place, frame: Frame, out: np.ndarray, what: str) -> str:
    """OR a placed source lattice into ``out`` conservatively; returns a note saying which path was taken.

    occ : (a, b, c) bool, source voxel (i, j, k) spans ``origin + [i, i+1] * voxel`` (source units) per axis.
    A SOLID source voxel that would land outside the frame is an error (space outside counts as free, so
    it would be lost), raised as a GridError naming ``what``.
    """
    idx = [np.flatnonzero(occ.any(axis=tuple(b for b in range(3) if b != a))) for a in range(3)]
    if len(idx[0]) == 0:
        return "no SOLID voxel"
    lo_i = [int(v[0]) for v in idx]
    hi_i = [int(v[-1]) + 1 for v in idx]
    crop = occ[lo_i[0]:hi_i[0], lo_i[1]:hi_i[1], lo_i[2]:hi_i[2]]
    n = frame.resolution
    if place.perm is not None:
        return _resample_aligned(crop, origin, voxel, units, place, frame, out, what, lo_i)
    # general rotation: each SOLID voxel's 8 corners, their bounding box, grown by the float-error bound
    solid = np.argwhere(crop).astype(float) + np.asarray(lo_i, dtype=float)
    check_memory(out.size + solid.nbytes * 30, f"{what}: resampling {len(solid)} rotated SOLID voxels")
    o = np.asarray(origin, dtype=float)
    m = place.matrix * (units * voxel)            # world metres per source index step
    base = place.apply((o * units).reshape(1, 3))[0]  # where source index (0, 0, 0)'s corner lands
    wlo = np.empty_like(solid)
    whi = np.empty_like(solid)
    # the hull of the 8 corners of [i, i+1]^3 mapped by x -> base + m x: per world axis the extremes
    mpos, mneg = np.clip(m, 0, None), np.clip(m, None, 0)
    for a in range(3):
        c = base[a] + solid @ m[a]
        wlo[:, a] = c + mneg[a].sum()
        whi[:, a] = c + mpos[a].sum()
    mag = float(max(np.abs(wlo).max(), np.abs(whi).max()))
    if outside(frame, wlo.min(axis=0) - frame.voxel * 1e-9, whi.max(axis=0)):
        raise GridError(f"{what}: the placed SOLID voxels span {_fmt(wlo.min(axis=0))} .. {_fmt(whi.max(axis=0))} m, "
                        f"outside environment.bounds {_fmt(frame.translate)} .. "
                        f"{_fmt(np.asarray(frame.translate) + frame.size)} m; enlarge the bounds "
                        f"(space outside the grid counts as free)")
    mark_aabbs(out, frame, wlo, whi, slack(frame, mag) + 1e-7 * (units * voxel / frame.voxel))
    return (f"rotated: {len(solid)} SOLID voxels resampled conservatively (each one's bounding box after "
            f"rotation) into the {n}^3 grid")


def _resample_aligned(crop: np.ndarray, origin: Sequence[float] | np.ndarray, voxel: float, units: float,
                      place: Place, frame: Frame, out: np.ndarray, what: str, lo_i: list[int]) -> str:
    n = frame.resolution
    per = Fraction(n) / _frac(frame.size)
    u, w = _frac(units), _frac(voxel)
    # world axis a takes source axis s (sign): transpose and flip the source so its axes are the world's
    perm = _axes(place, "_resample_aligned")
    srcs = [perm[a][0] for a in range(3)]
    arr = np.transpose(crop, srcs)
    spans = []
    for a in range(3):
        s, sign = perm[a]
        ta, fa = _frac(place.translate[a]), _frac(frame.translate[a])
        m = crop.shape[s]
        bounds = [(sign * u * (_frac(origin[s]) + (lo_i[s] + i) * w) + ta - fa) * per for i in range(m + 1)]
        if sign < 0:
            bounds = bounds[::-1]
            arr = np.flip(arr, axis=a)
        bounds = [_snap(b) for b in bounds]
        k0 = [math.floor(bounds[i]) for i in range(m)]
        k1 = [math.ceil(bounds[i + 1]) - 1 for i in range(m)]
        if k0[0] < 0 or k1[-1] > n - 1:
            lo_m = float(bounds[0] / per + fa)
            hi_m = float(bounds[-1] / per + fa)
            raise GridError(f"{what}: the placed SOLID voxels span {lo_m:.6g} .. {hi_m:.6g} m on axis "
                            f"{'xyz'[a]}, outside environment.bounds {float(fa):.6g} .. "
                            f"{float(fa) + frame.size:.6g} m; enlarge the bounds (space outside the grid "
                            f"counts as free)")
        spans.append((k0, k1))
    exact = all(k1[i] - k0[i] == 0 for k0, k1 in spans for i in range(len(k0))) and \
        all(k0[i + 1] == k0[i] + 1 for k0, _ in spans for i in range(len(k0) - 1))
    for a in range(3):  # expand one axis at a time
        k0, k1 = spans[a]
        base = k0[0]
        shape = list(arr.shape)
        shape[a] = k1[-1] - base + 1
        check_memory(out.size + arr.size + int(np.prod(shape)), f"{what}: resampling onto {n}^3")
        res = np.zeros(shape, dtype=bool)
        src = np.moveaxis(arr, a, 0)
        dst = np.moveaxis(res, a, 0)
        for i in range(src.shape[0]):
            dst[k0[i] - base:k1[i] - base + 1] |= src[i]
        arr = res
    x0, y0, z0 = spans[0][0][0], spans[1][0][0], spans[2][0][0]
    out[x0:x0 + arr.shape[0], y0:y0 + arr.shape[1], z0:z0 + arr.shape[2]] |= arr
    return ("on the common lattice: copied voxel for voxel" if exact else
            "off the common lattice: every Max voxel meeting a SOLID source voxel's interior marked (exact)")


SNAP = Fraction(1, 10 ** 9)  # voxels: a source voxel boundary this close to a lattice plane is on it


def _snap(b: Fraction) -> Fraction:
    """A boundary within SNAP (1e-9 voxel) of a lattice plane is taken as on it: the decimals a user writes
    are not binary fractions (0.3 and 3 x 0.1 differ by 2.8e-17 m as doubles), and without this a grid
    placed where its author meant it to sit on the lattice would grow by a voxel on every side. The
    tolerance (stated in docs/sources.md) can shave a sliver at most 1e-9 voxel thick off a source voxel."""
    r = round(b)
    return Fraction(r) if abs(b - r) <= SNAP else b


def _fmt(v) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in np.asarray(v).tolist()) + "]"
