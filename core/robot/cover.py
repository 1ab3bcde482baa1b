"""Conservative sphere covers of collision shapes: every point of the solid shape is in some sphere.

A cover, not a fit: the model checks spheres, so a point of the robot outside every sphere would be a
point it never checks. The argument per kind and the excess (how far the cover reaches beyond the shape)
are in ``docs/arm_geometry.md``. One bound serves every kind: a sphere of radius r whose centre has
signed distance sd to the shape (negative inside) reaches at most ``max(0, r + sd)`` beyond it
(:func:`cover_excess`), and the box and cylinder covers choose the coarsest cut that keeps it within
``max_excess``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from ..mesh import interior_voxels, surface_voxels, _balanced
from .shapes import ShapeLike, closest_on_triangles

__all__ = ["cover_shape", "cover_link", "cover_excess", "signed_distance", "signed_distance_mesh", "distance_to_triangles",
           "mesh_is_closed"]

_MAX_SPHERES = 200_000   # per shape: a finer cover is refused (ValueError) rather than built
_SEARCH = 2_000_000      # (n_x, n_y, n_z) combinations the box search enumerates at most
_U = 2.0 ** -53


def _check(max_excess: float) -> float:
    m = float(max_excess)
    if not (math.isfinite(m) and m > 0):
        raise ValueError(f"max_excess = {max_excess!r}: must be a positive number of metres")
    return m


def _to_link(shape: ShapeLike, centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    o = np.asarray(shape.origin, dtype=float).reshape(4, 4)
    return np.ascontiguousarray(centres @ o[:3, :3].T + o[:3, 3], dtype=float), np.asarray(radii, dtype=float)


def _grid_centres(half: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(prod n, 3): the centres of an n[0] x n[1] x n[2] cut of the box [-half, half]."""
    axes = [(-h + (np.arange(k) + 0.5) * (2 * h / k)) for h, k in zip(half, n, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _box_cover(size: tuple[float, ...], m: float) -> tuple[np.ndarray, np.ndarray]:
    """Cells of an n_x x n_y x n_z cut, each in the sphere of its half-diagonal h at its centre.

    A cell of edges d reaches h - min(d)/2 beyond it (its centre is min(d)/2 deep), and cells on the
    box's faces reach that far beyond the box: the cut with the fewest cells within m is taken. Cells
    span a thin extent whole (n = 1 there) when that is cheaper: a 1 cm finger gets one layer.
    """
    a = np.asarray(size, dtype=float).reshape(3)
    if np.any(a < 0) or not np.all(np.isfinite(a)):
        raise ValueError(f"box size {tuple(size)}: edges must be finite and >= 0")
    kmax = np.maximum(1, np.ceil(a / m)).astype(np.int64)   # cells of edge <= m always do (0.87 m)
    if int(np.prod(kmax)) <= _SEARCH:
        n = np.stack(np.meshgrid(*[np.arange(1, k + 1) for k in kmax], indexing="ij"), axis=-1).reshape(-1, 3)
        d = a / n
        excess = 0.5 * np.linalg.norm(d, axis=1) - 0.5 * d.min(axis=1)
        ok = excess <= m
        cost = np.where(ok, np.prod(n, axis=1), np.iinfo(np.int64).max)
        best = n[np.lexsort((excess, cost))[0]]
    else:
        best = kmax
    _limit(int(np.prod(best)), f"box {tuple(size)}")
    d = a / best
    centres = _grid_centres(a / 2, best)
    h = 0.5 * float(np.linalg.norm(d))
    depth = -np.minimum((np.abs(centres) - a / 2).max(axis=1), 0)
    return _deep_balls(centres, h, np.arange(len(centres)), depth, m)


def _cylinder_cover(rho: float, length: float, m: float) -> tuple[np.ndarray, np.ndarray]:
    """Slabs along the axis; wide cylinders also cut across, in square columns.

    n = 1: slab of length d in the sphere at its centre of radius sqrt(rho^2 + d^2/4) (it passes
    through the slab's rims). n >= 2: the square [-rho, rho]^2 cut into n x n columns, those meeting
    the disc kept, each column x slab in the sphere of its half-diagonal. The (n, slabs) with the
    fewest spheres whose bound max(0, r + sd(centre)) stays within m is taken; the end slabs are the
    worst (their centres are the shallowest).
    """
    if not (math.isfinite(rho) and math.isfinite(length) and rho >= 0 and length >= 0):
        raise ValueError(f"cylinder (radius {rho}, length {length}): must be finite and >= 0")
    nmax = max(1, math.ceil(6 * rho / m))
    smax = max(1, math.ceil(3 * length / m))
    if nmax * nmax * smax > 50 * _SEARCH:
        raise ValueError(f"cylinder (radius {rho}, length {length}) with max_excess {m}: too fine a cover")
    slabs = np.arange(1, smax + 1)
    d = length / slabs                                   # (S,)
    best: tuple[int, float, int, int] | None = None       # (count, bound, n, slabs)
    for n in range(1, nmax + 1):
        if n == 1:
            cell_dr = np.array([-rho])                    # the disc itself, about the axis
            r = np.sqrt(rho * rho + 0.25 * d * d)[None, :]
        else:
            cell_dr = _column_cells(rho, n)[1]
            if best is not None and len(cell_dr) >= best[0]:
                break                                     # even one slab is no better
            s = 2 * rho / n
            r = (0.5 * np.sqrt(2 * s * s + d * d))[None, :]
        dz = -0.5 * d[None, :]                            # the end slab's centre: d/2 deep axially
        dr = cell_dr[:, None]
        sd = np.hypot(np.maximum(dr, 0), np.maximum(dz, 0)) + np.minimum(np.maximum(dr, dz), 0)
        bound = np.maximum(0.0, r + sd).max(axis=0)      # (S,)
        count = len(cell_dr) * slabs
        for j in np.flatnonzero(bound <= m):
            cand = (int(count[j]), float(bound[j]), n, int(slabs[j]))
            if best is None or cand[:2] < best[:2]:
                best = cand
    if best is None:
        raise ValueError(f"cylinder (radius {rho}, length {length}): no cover within max_excess {m}")
    _, _, n, k = best
    _limit(best[0], f"cylinder (radius {rho}, length {length})")
    dk = length / k
    z = -0.5 * length + (np.arange(k) + 0.5) * dk
    if n == 1:
        xy = np.zeros((1, 2))
        radius = math.sqrt(rho * rho + 0.25 * dk * dk)
    else:
        xy = _column_cells(rho, n)[0]
        s = 2 * rho / n
        radius = 0.5 * math.sqrt(2 * s * s + dk * dk)
    centres = np.concatenate([np.repeat(xy, k, axis=0), np.tile(z, len(xy))[:, None]], axis=1)
    depth = -np.minimum(np.maximum(np.hypot(centres[:, 0], centres[:, 1]) - rho,
                                   np.abs(centres[:, 2]) - 0.5 * length), 0)
    return _deep_balls(centres, radius, np.arange(len(centres)), depth, m)


def _column_cells(rho: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The n x n columns of [-rho, rho]^2 that meet the disc: centres (c, 2), and their |xy| - rho (c,)."""
    s = 2 * rho / n
    x0 = -rho + np.arange(n) * s
    lo = np.stack(np.meshgrid(x0, x0, indexing="ij"), axis=-1).reshape(-1, 2)
    near = np.clip(0.0, lo, lo + s)                       # the column's point nearest the axis
    keep = np.einsum("ij,ij->i", near, near) <= rho * rho
    c = lo[keep] + 0.5 * s
    return c, np.hypot(c[:, 0], c[:, 1]) - rho


def _mesh_triangles(shape: ShapeLike) -> np.ndarray:
    if shape.vertices is None or shape.faces is None:
        raise ValueError(f"mesh shape of link {shape.link!r}: needs vertices and faces")
    v = np.asarray(shape.vertices, dtype=float).reshape(-1, 3)
    f = np.asarray(shape.faces, dtype=np.int64).reshape(-1, 3)
    if not len(f) or not np.all(np.isfinite(v)):
        raise ValueError(f"mesh shape of link {shape.link!r}: needs triangles with finite vertices")
    return v[f]


def mesh_is_closed(tri: np.ndarray) -> bool:
    """(F, 3, 3): do the triangles, with bit-equal vertices merged, bound a solid (every edge matched)?"""
    _, inv = np.unique(tri.reshape(-1, 3), axis=0, return_inverse=True)
    return _balanced(inv.reshape(-1, 3))


def _mesh_cover(tri: np.ndarray, m: float) -> tuple[np.ndarray, np.ndarray]:
    """Cubes of edge e = m / sqrt(3) over the bounding box; kept: those the surface touches (the
    project's conservative SAT, core/mesh.py) and, for a closed mesh, those whose centre is inside (its
    exact winding fill). Each kept cube is in its circumsphere (e sqrt(3) / 2), except the cubes that
    lie whole in a deep ball: centre inside at depth D (float distance to the triangles, winding sign),
    radius D + m, so it reaches m beyond the mesh at most.
    """
    e = m / math.sqrt(3)
    vmin, vmax = tri.reshape(-1, 3).min(axis=0), tri.reshape(-1, 3).max(axis=0)
    dims = np.maximum(1, np.ceil((vmax - vmin) / e)).astype(np.int64)
    n = int(dims.max())
    _limit(int(np.prod(dims)), f"mesh of {len(tri)} triangles (bounding box cubes)")
    origin = 0.5 * (vmin + vmax) - 0.5 * dims * e
    tv = (tri - origin) / e
    # the rounding of tri - origin and of the division, in cube units (as core/mesh.py states it)
    err = 4 * _U * (np.abs(tri).max(axis=(1, 2)) + float(np.abs(origin).max()) + n * e) / e
    occ = surface_voxels(tv, n, vertex_error=err)
    surface = occ.copy()
    closed = mesh_is_closed(tri)
    if closed:
        interior_voxels(tv, n, occ=occ, what="the mesh cover")
    kept = occ[:dims[0], :dims[1], :dims[2]]
    cubes = np.argwhere(kept)
    deep = ~surface[cubes[:, 0], cubes[:, 1], cubes[:, 2]]   # centre inside, no surface in the cube
    cc = origin + (cubes + 0.5) * e                        # (K, 3) kept cube centres
    half_diag = e * math.sqrt(3) / 2
    if closed and len(cubes) > 8:
        # candidates: every other interior cube per axis (their depth is a distance to the triangles)
        cand = np.flatnonzero(deep & np.all(cubes % 2 == 0, axis=1))
        return _deep_balls(cc, half_diag, cand, distance_to_triangles(tri, cc[cand]), m)
    return cc, np.full(len(cc), half_diag)


def _deep_balls(cc: np.ndarray, half_diag: float, cand: np.ndarray, depth: np.ndarray,
                m: float) -> tuple[np.ndarray, np.ndarray]:
    """Cells (centres cc (K, 3), each inside the sphere of radius half_diag at its centre) -> spheres.

    A cell centre cc[cand[i]] at depth depth[i] inside the shape takes a ball of radius depth + m (it
    reaches m beyond the shape at most) that replaces every cell lying whole in it; deepest first. The
    other cells keep their own sphere, so every cell is still in some sphere.
    """
    # cells sorted by x, so each ball looks only at the slice of x it can reach
    by_x = np.argsort(cc[:, 0], kind="stable")
    rank = np.empty(len(cc), dtype=np.int64)
    rank[by_x] = np.arange(len(cc))
    cc, xs = cc[by_x], cc[by_x, 0]
    cand = rank[cand]
    covered = np.zeros(len(cc), dtype=bool)
    centres, radii = [], []
    order = np.argsort(-depth)
    for i in order[depth[order] + m > 2 * half_diag]:
        j = cand[i]
        if covered[j]:
            continue
        r = float(depth[i]) + m
        a = int(np.searchsorted(xs, xs[j] - r, side="left"))
        b = int(np.searchsorted(xs, xs[j] + r, side="right"))
        inside = ~covered[a:b] & (np.linalg.norm(cc[a:b] - cc[j], axis=1) + half_diag <= r)
        if int(inside.sum()) < 2:
            continue
        covered[a:b] |= inside
        centres.append(cc[j][None])
        radii.append(np.array([r]))
    centres.append(cc[~covered])
    radii.append(np.full(int((~covered).sum()), half_diag))
    return np.concatenate(centres), np.concatenate(radii)


def distance_to_triangles(tri: np.ndarray, p: np.ndarray, chunk: int = 1 << 19) -> np.ndarray:
    """Distance (metres) of points p (k, 3) to the nearest of the triangles tri (F, 3, 3)."""
    p = np.asarray(p, dtype=float).reshape(-1, 3)
    dist = np.full(len(p), np.inf)
    rows = max(1, chunk // len(tri))
    for a in range(0, len(p), rows):
        q = p[a:a + rows]
        pp = np.repeat(q, len(tri), axis=0)
        tt = np.tile(tri, (len(q), 1, 1))
        x = closest_on_triangles(pp, tt[:, 0], tt[:, 1], tt[:, 2])
        dist[a:a + len(q)] = np.linalg.norm(x - pp, axis=1).reshape(len(q), -1).min(axis=1)
    return dist


def signed_distance_mesh(tri: np.ndarray, p: np.ndarray, chunk: int = 1 << 19) -> np.ndarray:
    """Signed distance (metres, negative inside) of points p (k, 3) to the mesh tri (F, 3, 3).

    The magnitude is the distance to the nearest triangle; the sign is the generalised winding number
    (sum of solid angles / 4 pi > 1/2 means inside), meaningful for a closed mesh. Used for excess
    bounds only, never to decide what is covered.
    """
    p = np.asarray(p, dtype=float).reshape(-1, 3)
    dist = distance_to_triangles(tri, p, chunk)
    wind = np.zeros(len(p))
    rows = max(1, chunk // len(tri))
    for a in range(0, len(p), rows):
        q = p[a:a + rows]
        k = len(q)
        # Van Oosterom-Strackee solid angle of each triangle seen from each point
        A, B, C = (np.tile(tri[:, i], (k, 1)) - np.repeat(q, len(tri), axis=0) for i in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=1) for v in (A, B, C))
        num = np.einsum("ij,ij->i", A, np.cross(B, C))
        den = (la * lb * lc + np.einsum("ij,ij->i", A, B) * lc + np.einsum("ij,ij->i", A, C) * lb
               + np.einsum("ij,ij->i", B, C) * la)
        wind[a:a + k] = (2 * np.arctan2(num, den)).reshape(k, -1).sum(axis=1) / (4 * np.pi)
    return np.where(np.abs(wind) > 0.5, -dist, dist)


def signed_distance(shape: ShapeLike, p: np.ndarray) -> np.ndarray:
    """Signed distance (metres, negative inside) of points p (k, 3), in the shape frame, to the shape.

    For a mesh that does not bound a solid, the distance to its surface (never negative).
    """
    p = np.asarray(p, dtype=float).reshape(-1, 3)
    if shape.kind == "sphere":
        return np.linalg.norm(p, axis=1) - float(shape.size[0])
    if shape.kind == "box":
        q = np.abs(p) - 0.5 * np.asarray(shape.size, dtype=float)
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    if shape.kind == "cylinder":
        dr = np.hypot(p[:, 0], p[:, 1]) - float(shape.size[0])
        dz = np.abs(p[:, 2]) - 0.5 * float(shape.size[1])
        return np.hypot(np.maximum(dr, 0), np.maximum(dz, 0)) + np.minimum(np.maximum(dr, dz), 0)
    if shape.kind == "mesh":
        tri = _mesh_triangles(shape)
        sd = signed_distance_mesh(tri, p)
        return sd if mesh_is_closed(tri) else np.abs(sd)
    raise ValueError(f"shape kind {shape.kind!r}: must be box, cylinder, sphere or mesh")


def cover_excess(shape: ShapeLike, centres: np.ndarray, radii: np.ndarray) -> float:
    """A bound (metres) on how far the spheres (centres (k, 3) link frame, radii (k,)) reach beyond the
    shape: max over spheres of max(0, r + sd(centre)); every point of a sphere is within r of its centre."""
    o = np.asarray(shape.origin, dtype=float).reshape(4, 4)
    local = (np.asarray(centres, dtype=float).reshape(-1, 3) - o[:3, 3]) @ o[:3, :3]
    if not len(local):
        return 0.0
    return float(np.maximum(0.0, np.asarray(radii, dtype=float) + signed_distance(shape, local)).max())


def _limit(count: int, what: str) -> None:
    if count > _MAX_SPHERES:
        raise ValueError(f"{what}: the cover needs {count} spheres (more than {_MAX_SPHERES}); "
                         f"raise max_excess")


def cover_shape(shape: ShapeLike, max_excess: float) -> tuple[np.ndarray, np.ndarray]:
    """Spheres whose union contains every point of the solid shape (interior, faces, edges, corners).

    shape : see :class:`~voxcegar.core.robot.shapes.ShapeLike`; max_excess : metres, how far the cover
    may reach beyond the shape (larger: fewer, bigger spheres). Returns (centres (k, 3) metres in the
    LINK frame, radii (k,) metres), float64. Guaranteed excess: sphere 0; box and cylinder <= max_excess;
    mesh <= max_excess for a closed mesh (cubes the surface touches: their centre is within e sqrt(3)/2
    of it), while a mesh that bounds no solid (not closed once bit-equal vertices merge) is covered as
    its surface only (the caller decides what its inside is).
    """
    m = _check(max_excess)
    if shape.kind == "sphere":
        return _to_link(shape, np.zeros((1, 3)), np.array([float(shape.size[0])]))
    if shape.kind == "box":
        return _to_link(shape, *_box_cover(tuple(shape.size), m))
    if shape.kind == "cylinder":
        return _to_link(shape, *_cylinder_cover(float(shape.size[0]), float(shape.size[1]), m))
    if shape.kind == "mesh":
        return _to_link(shape, *_mesh_cover(_mesh_triangles(shape), m))
    raise ValueError(f"shape kind {shape.kind!r}: must be box, cylinder, sphere or mesh")


def cover_link(shapes: Iterable[ShapeLike], max_excess: float,
               padding: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The covers of a link's shapes, concatenated, every radius grown by ``padding`` (metres >= 0).

    Returns (centres (k, 3) metres, link frame; radii (k,) metres).
    """
    if not (math.isfinite(float(padding)) and float(padding) >= 0):
        raise ValueError(f"padding = {padding!r}: must be a number of metres >= 0")
    parts = [cover_shape(s, max_excess) for s in shapes]
    if not parts:
        return np.zeros((0, 3)), np.zeros(0)
    return np.concatenate([c for c, _ in parts]), np.concatenate([r for _, r in parts]) + float(padding)
