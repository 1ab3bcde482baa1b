"""Triangle meshes (STL, OBJ, PLY, ... anything trimesh loads) -> a conservative voxel grid.

Surface: a voxel is SOLID when any point of any triangle touches it (closed voxel, faces and edges
included). The test is the separating-axis test of a triangle against a box (Akenine-Moeller: the 3 box
axes, the normal, the 9 edge x axis products), vectorised in numpy over (triangle, candidate voxel)
pairs, the candidates being each triangle's bounding box. Any axis proves separation, exact or not, so
only the projections must be right: all three vertices are projected on every axis (a sliver's normal
is rounding noise), and the box's half-side is 0.5 + 1e-6 + 8 u M (+ the caller's vertex error), which
covers the float error of the projections (u = 2^-53, M the triangle's largest coordinate in voxels).
Rounding can only add voxels, never drop one; degenerate triangles (segments, points) are kept too.

Interior (``fill``, closed meshes only: watertight, or a union of closed bodies, every directed edge
matched by its reverse): a voxel whose centre is inside (nonzero winding along +z, which includes odd
parity) is SOLID too. The xy point-in-triangle test runs in exact integers (int64, or Python integers
for vertices beyond 2^26 voxels) on vertices snapped to a 1/q-voxel lattice, with a symbolic
perturbation of the column point (x + e, y + e^2) that decides the ties (a ray through an edge or a
vertex is counted exactly once). Why snapping is harmless: a voxel the surface does not touch has its
centre more than 0.5 voxel (per axis) from the surface, and snapping moves the surface by at most
1/(2q) <= 1/16 voxel per axis, so the inside or outside of such a centre does not change; a voxel whose
classification could change is a surface voxel and SOLID anyway. The same holds for the float rounding
of the crossing's z while it is below 0.25 voxel; beyond (z over ~1e14 voxels) it is exact in fractions.
The fill is never dropped silently: what it cannot do is refused with a GridError.

Units: the mesh's own length unit is given (``units``); everything returned is metres.
"""

from __future__ import annotations

import math
import os
from fractions import Fraction
from collections.abc import Sequence

import numpy as np

from .grid import GridError, VoxelGrid, check_frame, check_memory, grid_memory_limit, is_pow2

__all__ = ["UNITS", "voxelize_mesh", "surface_voxels", "interior_voxels"]

# metres per mesh unit
UNITS: dict[str, float] = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "inch": 0.0254}

_EPS = 1e-6  # voxel units added to the box's half-side in the SAT test: inclusive slack
_CHUNK = 1 << 18  # (triangle, voxel) pairs per vectorised batch (~20 MB of temporaries per array set)
_MAX_Q = 1 << 20  # finest snapping lattice for the fill, per voxel


def _balanced(faces: np.ndarray) -> bool:
    """Every directed edge a->b is matched by as many b->a: a closed, consistently oriented surface.

    True for a union of closed bodies that touch along edges (which is not "watertight" for
    trimesh, since such an edge has four faces); their inside is well defined by the winding rule.
    """
    f = np.asarray(faces, dtype=np.int64)
    a = f.reshape(-1)
    b = f[:, [1, 2, 0]].reshape(-1)
    v = int(f.max()) + 1
    keys, counts = np.unique(a * v + b, return_counts=True)
    rev = (keys % v) * v + keys // v
    pos = np.searchsorted(keys, rev)
    pos = np.minimum(pos, len(keys) - 1)
    return bool(np.all((keys[pos] == rev) & (counts[pos] == counts)))


def _closed(trimesh, tri: np.ndarray) -> bool:
    """Is the (F, 3, 3) triangle soup a closed surface: bit-equal vertices merged, or trimesh's merge?

    Exact merging first (no arithmetic, any magnitude); trimesh's tolerant merge (which rounds
    coordinates and warns on huge ones) only when that finds the mesh open, with its warnings silenced.
    A wrong "closed" only adds SOLID voxels (the fill), never removes one.
    """
    _, inv = np.unique(tri.reshape(-1, 3), axis=0, return_inverse=True)
    if _balanced(inv.reshape(-1, 3)):
        return True
    import warnings
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        solid = trimesh.Trimesh(vertices=tri.reshape(-1, 3), faces=np.arange(3 * len(tri)).reshape(-1, 3),
                                process=True)  # merged vertices, for the edge topology only
        return bool(solid.is_watertight or _balanced(solid.faces))


def _load(path: str):
    try:
        import trimesh
    except ImportError:
        raise GridError(f"{path}: reading meshes needs trimesh: pip install 'voxcegar[mesh]'") from None
    if not os.path.isfile(path):
        raise GridError(f"{path}: no such file")
    try:
        # process=False: the triangles exactly as in the file (merging vertices would move them by up to
        # trimesh's merge tolerance, which the conservative surface test must not depend on).
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types (ValueError, KeyError, struct.error, ...)
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise GridError(f"{path}: cannot read as a mesh: {msg}") from None
    faces = getattr(mesh, "faces", None)
    if faces is None or len(faces) == 0:
        raise GridError(f"{path}: empty mesh (no triangles)")
    return trimesh, mesh


def _pairs(lo: np.ndarray, dims: np.ndarray):
    """Yield (tri, idx) batches enumerating, for each row t, the integer boxes lo[t] + [0, dims[t]).

    lo, dims : (F, d) int64, dims >= 1. tri : (k,) row numbers; idx : (k, d) int64 indices.
    """
    counts = np.prod(dims, axis=1)
    cum = np.cumsum(counts)
    total = int(cum[-1]) if len(cum) else 0
    starts = cum - counts
    d = dims.shape[1]
    for a in range(0, total, _CHUNK):
        g = np.arange(a, min(total, a + _CHUNK), dtype=np.int64)
        t = np.searchsorted(cum, g, side="right")
        local = g - starts[t]
        idx = np.empty((len(g), d), dtype=np.int64)
        for axis in range(d - 1, -1, -1):
            n = dims[t, axis]
            idx[:, axis] = lo[t, axis] + local % n
            local //= n
        yield t, idx


def surface_voxels(tri: np.ndarray, resolution: int, occ: np.ndarray | None = None,
                   vertex_error: float | np.ndarray = 0.0) -> np.ndarray:
    """Mark every voxel of an n^3 grid that a triangle touches (SAT, inclusive, never misses).

    tri : (F, 3, 3) float, vertices in voxel units (voxel (i, j, k) is [i, i+1] x [j, j+1] x [k, k+1]).
    vertex_error : float or (F,) float, voxel units: how far each triangle's vertices may be from the
    true ones (the caller's rounding); every voxel within that distance counts as touched too.
    Returns occ : (n, n, n) bool (the given one, or a new one), with the touched voxels set.

    Any axis that separates the projections proves the closed box and the triangle disjoint, so the
    axes need not be exact; only the projections must be, up to the slack. Hence all three vertices
    are projected on the normal too (a sliver's computed normal is rounding noise, not perpendicular
    to its edges), and the slack covers a bound on the float error of the projections.
    """
    n = resolution
    if occ is None:
        occ = np.zeros((n, n, n), dtype=bool)
    tri = np.asarray(tri, dtype=float)
    if not len(tri):
        return occ
    # per-triangle half-side of the box: 0.5 + slack. A projection a.(t - c) computed in floats is off
    # by at most 4.01 u |a|_1 M (M >= |t - c|_inf: the rounding of t - c, then of a 3-term dot product;
    # u = 2^-53), and the box radius h |a|_1 by 2 u of itself, so a half-side of
    # 0.5 + 1e-6 + 8 u M + vertex_error separates only what is disjoint from the closed box.
    big = np.abs(tri).max(axis=(1, 2)) + n + 1.0
    h = 0.5 + _EPS + 8 * 2.0 ** -53 * big + np.broadcast_to(np.asarray(vertex_error, dtype=float), big.shape)
    tmin = np.clip(tri.min(axis=1), -2.0, n + 1.0)
    tmax = np.clip(tri.max(axis=1), -2.0, n + 1.0)
    # voxel i overlaps [tmin, tmax] widened by the slack iff i + 1 >= tmin - s and i <= tmax + s
    s = (h - 0.5)[:, None]
    lo = np.maximum(np.ceil(tmin - 1.0 - s), 0).astype(np.int64)
    hi = np.minimum(np.floor(tmax + s), n - 1).astype(np.int64)
    keep = np.all(hi >= lo, axis=1)
    tri, lo, hi, h = tri[keep], lo[keep], hi[keep], h[keep]
    if not len(tri):
        return occ
    e = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], axis=1)  # (F, 3, 3)
    normal = np.cross(e[:, 0], e[:, 1])  # any vector is a valid axis; zero never separates
    nr = h * np.abs(normal).sum(axis=1)
    for t, idx in _pairs(lo, hi - lo + 1):
        v = tri[t] - (idx + 0.5)[:, None, :]  # (k, 3 vertices, 3) relative to the voxel centre
        d = np.einsum("kj,kvj->kv", normal[t], v)  # (k, 3): every vertex on the normal
        sep = (d.min(axis=1) > nr[t]) | (d.max(axis=1) < -nr[t])
        et = e[t]
        ht = h[t]
        vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]  # (k, 3)
        for i in range(3):
            ex, ey, ez = et[:, i, 0:1], et[:, i, 1:2], et[:, i, 2:3]  # (k, 1)
            for p, r in ((ez * vy - ey * vz, np.abs(ez) + np.abs(ey)),   # edge x X
                         (ex * vz - ez * vx, np.abs(ez) + np.abs(ex)),   # edge x Y
                         (ey * vx - ex * vy, np.abs(ey) + np.abs(ex))):  # edge x Z
                r = ht * r[:, 0]
                p0, p1, p2 = p[:, 0], p[:, 1], p[:, 2]  # (column-wise: faster than p.min(axis=1))
                sep |= (np.minimum(np.minimum(p0, p1), p2) > r) | (np.maximum(np.maximum(p0, p1), p2) < -r)
        # (the 3 box-face axes are implied by the candidate range, which is inclusive by the slack)
        hit = idx[~sep]
        occ[hit[:, 0], hit[:, 1], hit[:, 2]] = True
    return occ


def _orient_sign(ax, ay, bx, by, px, py) -> tuple[np.ndarray, np.ndarray]:
    """Sign of the edge function of a->b at p, perturbed to p + (e, e^2); int64 or Python ints, exact."""
    dx, dy = bx - ax, by - ay
    w = dx * (py - ay) - dy * (px - ax)
    s = np.sign(w).astype(np.int64)
    tie = s == 0
    s[tie] = np.where(dy[tie] != 0, -np.sign(dy[tie]), np.sign(dx[tie])).astype(np.int64)
    return s, w


_U = 2.0 ** -53  # unit roundoff of float64
_SLAB = 1 << 22  # winding counters per slab of x rows in the fill's final pass (float64: 32 MB)


# long on purpose: the exact winding fill in sequence (snap, crossings, exact ties, accumulate), sharing the sparse crossing arrays; each step is commented


def interior_voxels(tri: np.ndarray, resolution: int, occ: np.ndarray | None = None,
                    memory_limit: int | None = None, what: str = "the mesh fill") -> np.ndarray:
    """Set the voxels of an n^3 grid whose centre is inside a closed mesh (nonzero winding along +z).

    tri : (F, 3, 3) float, voxel units, any finite magnitude (below 2^900). Returns occ : (n, n, n) bool
    (the given one, or a new one) with the inside centres set. The crossings are kept sparse, as
    (column, height, sign), and summed slab by slab, so the only dense array is ``occ``; their memory
    counts against ``memory_limit`` (bytes, default the grid budget) and is refused with a GridError
    naming ``what`` before it is allocated.

    Nonzero winding includes odd parity (an odd count of +-1 is never 0), so overlapping bodies and
    inconsistently oriented closed meshes are both filled at least as much as parity fills them.
    Exactness: xy is snapped to a 1/q lattice and tested in integers, int64 while the coordinates fit
    (|x| q <= 2^29), Python integers beyond that (a far vertex is slow, never wrong). The crossing's
    height is a float convex combination, off by at most ~16 u max|z|; when that could pass a centre
    by 0.25 voxel or more (z beyond ~1e14 voxels) it is decided in fractions.
    """
    n = resolution
    limit = grid_memory_limit() if memory_limit is None else memory_limit
    if occ is None:
        check_memory(n ** 3, f"{what}: a {n}^3 grid", limit)
        occ = np.zeros((n, n, n), dtype=bool)
    tri = np.asarray(tri, dtype=float)
    # crossings below every centre toggle nothing (those above the grid still count); a float bounding
    # box with a margin of one voxel (more than the snapping moves anything) preselects the triangles
    keep = tri[:, :, 2].max(axis=1) > 0.0
    keep &= np.all((tri[:, :, :2].max(axis=1) > -1.0) & (tri[:, :, :2].min(axis=1) < n + 1.0), axis=1)
    tri = tri[keep]
    if not len(tri):
        return occ
    if not np.abs(tri).max() < 2.0 ** 900:
        raise GridError(f"{what}: vertex coordinates beyond 2^900 voxels cannot be filled exactly")
    axy = np.abs(tri[:, :, :2]).max(axis=(1, 2))
    big = max(float(axy.max()), float(n)) + 1.0
    # the lattice: as fine as int64 allows for every vertex, but never coarser than 1/8 voxel (then the
    # vertices beyond 2^26 voxels take the Python-integer path)
    q = max(8, min(_MAX_Q, 1 << max(0, int(math.floor(math.log2(2.0 ** 29 / big))))))
    near = axy * q <= 2.0 ** 29
    # exact: x * q is a power-of-two scaling (no rounding below 2^1023), rint is the snapping
    xy_f = np.rint(tri[:, :, :2] * q)
    keys, signs, held = [], [], 0
    for part in (near, ~near):
        if not part.any():
            continue
        t_part = tri[part]
        if part is near:
            xy = xy_f[part].astype(np.int64)  # (F, 3, 2)
        else:
            xy = np.vectorize(int, otypes=[object])(xy_f[part])
        # candidate columns from the snapped coordinates: centre i*q + q/2 within [min, max]
        lo = np.maximum(-((q // 2 - xy.min(axis=1)) // q), 0)
        hi = np.minimum((xy.max(axis=1) - q // 2) // q, n - 1)
        ok = np.all(hi >= lo, axis=1)
        t_part, xy = t_part[ok], xy[ok]
        lo, hi = lo[ok].astype(np.int64), hi[ok].astype(np.int64)
        z = t_part[:, :, 2]
        zerr = 16 * _U * np.abs(z).max(axis=1)  # (F,) bound on the float crossing height's error
        for t, idx in _pairs(lo, hi - lo + 1):
            px = idx[:, 0] * q + q // 2
            py = idx[:, 1] * q + q // 2
            if part is not near:
                px, py = px.astype(object), py.astype(object)
            x0, y0 = xy[t, 0, 0], xy[t, 0, 1]
            x1, y1 = xy[t, 1, 0], xy[t, 1, 1]
            x2, y2 = xy[t, 2, 0], xy[t, 2, 1]
            s0, w0 = _orient_sign(x1, y1, x2, y2, px, py)  # opposite vertex 0
            s1, w1 = _orient_sign(x2, y2, x0, y0, px, py)
            s2, w2 = _orient_sign(x0, y0, x1, y1, px, py)
            inside = ((s0 > 0) & (s1 > 0) & (s2 > 0)) | ((s0 < 0) & (s1 < 0) & (s2 < 0))
            area = w0 + w1 + w2  # twice the signed xy area: the face's z sense
            inside &= (area != 0).astype(bool)  # (never false when inside: a zero-area projection has mixed signs)
            if not inside.any():
                continue
            t, idx = t[inside], idx[inside]
            wi = np.stack([w0[inside], w1[inside], w2[inside]], axis=1)
            w = wi.astype(float)
            zc = (w * z[t]).sum(axis=1) / w.sum(axis=1)  # a convex combination: within the triangle
            m = np.clip(np.ceil(zc - 0.5), 0, n).astype(np.int64)  # centres k + 0.5 < zc
            # a height off by less than 0.25 voxel is harmless (a centre it moves across is within
            # 0.5 voxel of the surface: a surface voxel); beyond, decide in fractions
            unsure = np.flatnonzero(zerr[t] >= 0.25)
            for r in unsure.tolist():
                ws = [int(v) for v in wi[r]]
                exact = sum(Fraction(a) * Fraction(float(b)) for a, b in zip(ws, z[t[r]], strict=True)) / sum(ws)
                m[r] = min(n, max(0, math.ceil(exact - Fraction(1, 2))))
            sign = np.sign(area[inside].astype(float)).astype(np.int8)
            held += 9 * len(m)
            # the sparse crossings, and at the end their sorted copies: about 3 x 9 bytes each
            check_memory(occ.nbytes + 400 * _CHUNK + 3 * held, f"{what}: the ray crossings", limit)
            keys.append((idx[:, 0] * n + idx[:, 1]) * (n + 1) + m)
            signs.append(sign)
    if not keys:
        return occ
    key = np.concatenate(keys)
    sign = np.concatenate(signs)
    del keys, signs
    order = np.argsort(key, kind="stable")
    key, sign = key[order], sign[order]
    del order
    # voxel k is inside iff the signed crossings above its centre (m > k) do not cancel
    rows = max(1, _SLAB // (n * (n + 1)))
    for i0 in range(0, n, rows):
        i1 = min(n, i0 + rows)
        a, b = np.searchsorted(key, [i0 * n * (n + 1), i1 * n * (n + 1)])
        if a == b:
            continue
        wind = np.bincount(key[a:b] - i0 * n * (n + 1), weights=sign[a:b],
                           minlength=(i1 - i0) * n * (n + 1)).reshape(i1 - i0, n, n + 1)
        above = np.cumsum(wind[:, :, ::-1], axis=2)[:, :, ::-1]
        occ[i0:i1] |= above[:, :, 1:] != 0
    return occ


def voxelize_mesh(path: str | os.PathLike, units: str = "m", resolution: int = 128,
                  bounds_min: Sequence[float] | None = None, bounds_size: float | None = None,
                  fill: bool = True) -> tuple[VoxelGrid, list[str]]:
    """A mesh file -> a conservative n^3 grid (n = ``resolution``) and notes on what was done.

    units : the mesh's length unit (m, mm, cm, inch); bounds_min (3,) and bounds_size, metres: the cube
    covered (default: the mesh's bounding box made a cube and padded by one voxel on each side).
    Every voxel the surface touches is SOLID; with ``fill`` and a watertight mesh, so is every voxel
    whose centre is inside. Raises GridError (one line, naming the file) on any problem.
    """
    path = str(path)
    if units not in UNITS:
        raise GridError(f"{path}: units = {units!r}: unknown; use one of {', '.join(UNITS)}")
    if not (isinstance(resolution, int) and is_pow2(resolution)):
        raise GridError(f"{path}: resolution = {resolution!r}: must be a power of two")
    if (bounds_min is None) != (bounds_size is None):
        raise GridError(f"{path}: give both bounds_min and bounds_size, or neither")
    limit = grid_memory_limit()
    n = resolution
    # the dense grid and the vectorised chunk's temporaries, before the file is even read
    check_memory(n ** 3 + 400 * _CHUNK, f"{path}: resolution = {n}: the {n}^3 voxel grid and its work space",
                 limit)
    trimesh, mesh = _load(path)
    tri = np.asarray(mesh.triangles, dtype=float) * UNITS[units]  # (F, 3, 3) metres
    if not np.all(np.isfinite(tri)):
        raise GridError(f"{path}: the mesh has non-finite vertex coordinates")
    # the triangles in metres and in voxel units (72 bytes each), the merged copy for the topology
    check_memory(n ** 3 + 400 * _CHUNK + 3 * tri.nbytes,
                 f"{path}: resolution = {n}: the {n}^3 voxel grid and {len(tri)} triangles", limit)
    mlo, mhi = tri.reshape(-1, 3).min(axis=0), tri.reshape(-1, 3).max(axis=0)
    notes = [f"mesh of {len(tri)} triangles, {units}; bounding box {_fmt(mlo)} .. {_fmt(mhi)} m"]
    if bounds_min is None:
        extent = float((mhi - mlo).max())
        if not extent > 0:
            raise GridError(f"{path}: the mesh is a single point (zero extent); give bounds")
        if n < 4:
            raise GridError(f"{path}: resolution = {n}: at least 4 is needed without bounds "
                            f"(the cube is padded by one voxel on each side)")
        size = extent * n / (n - 2)
        origin = (mlo + mhi) / 2 - size / 2
        notes.append(f"bounds: the bounding box made a cube of side {size:.6g} m from {_fmt(origin)}, "
                     f"padded by one voxel")
    else:
        origin = np.asarray(bounds_min, dtype=float).reshape(3)
        if bounds_size is None:
            raise GridError(f"{path}: bounds need a size")
        size = float(bounds_size)
        if not (np.all(np.isfinite(origin)) and math.isfinite(size) and size > 0):
            raise GridError(f"{path}: bounds must be finite with a positive size")
        top = origin + size
        if np.any(mhi < origin) or np.any(mlo > top):
            raise GridError(f"{path}: the mesh (bounding box {_fmt(mlo)} .. {_fmt(mhi)} m) lies entirely "
                            f"outside the bounds {_fmt(origin)} .. {_fmt(top)} m (check units = {units!r})")
        if np.any(mlo < origin) or np.any(mhi > top):
            notes.append(f"warning: the mesh (bounding box {_fmt(mlo)} .. {_fmt(mhi)} m) extends outside the "
                         f"bounds {_fmt(origin)} .. {_fmt(top)} m; the part outside is not in the grid "
                         f"(space outside counts as free)")
    vs = size / n
    check_frame(origin, size, n, path, "bounds.min", "bounds.size")
    with np.errstate(over="ignore"):
        tv = (tri - origin) / vs  # voxel units
    if not np.all(np.isfinite(tv)):
        raise GridError(f"{path}: vertex coordinates too far from the grid: they overflow in voxel units "
                        f"(voxel {vs:.4g} m)")
    # rounding of the metres (units), of tri - origin and of the division: at most 4 u of the magnitudes
    err = 4 * 2.0 ** -53 * (np.abs(tri).max(axis=(1, 2)) + float(np.abs(origin).max()) + size) / vs
    occ = surface_voxels(tv, n, vertex_error=err)
    n_surface = int(np.count_nonzero(occ))
    if fill:
        if not _closed(trimesh, tri):
            notes.append("warning: the mesh is not watertight, so its interior is not filled (surface voxels only): "
                         "a motion entirely inside it would not collide")
        else:
            interior_voxels(tv, n, occ=occ, memory_limit=limit, what=f"{path}: fill = true")
            notes.append(f"watertight: interior filled ({int(np.count_nonzero(occ)) - n_surface} "
                         f"voxels inside besides the surface)")
    notes.append(f"voxelised at {n}^3 (voxel {vs:.4g} m): {n_surface} surface voxels, conservatively")
    if not occ.any():
        notes.append("warning: no voxel is SOLID (no triangle reaches into the bounds)")
    return VoxelGrid(occ, origin, float(size)), notes


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in np.asarray(v).tolist()) + "]"
