"""Sphere covers of collision shapes as cells that can be split: selective refinement of the robot's geometry.

A cell is an axis-aligned box [lo, hi] in a shape's own frame. The cells of a shape tile a box that contains
the shape (its own extent: a box's edges, a cylinder's [-r, r]^2 x [-L/2, L/2], a mesh's bounding box), so
every point of the shape lies in some cell; each cell's sphere contains the cell's part of the shape:

* box, mesh: the cell's circumsphere (it contains the whole cell);
* cylinder: the circumsphere of the cell clipped to the cylinder's extent, or, when the cell spans the whole
  cross-section [-r, r]^2, the sphere on the axis of radius sqrt(r^2 + (dz/2)^2), which contains the slab of
  the cylinder between the cell's z faces (every point is within r of the axis and dz/2 of the slab's middle);
* sphere: the shape itself (its cover is exact; it is never split).

A cell that cannot contain a point of the shape is dropped: for a cylinder, a cell whose cross-section stays
farther than r from the axis; for a mesh, a cell no triangle's bounding box meets and (closed meshes) whose
centre is outside (such a cell has no point of the surface, and its centre decides inside for all of it).

Refinement splits one cell in two across the axis that makes the larger child sphere smallest, so a sphere
that touches a SOLID voxel the shape does not is replaced by two smaller ones (docs/geometry.md).
"""

from __future__ import annotations

import numpy as np

#: a cell whose sphere is smaller than this (metres) is not split further
MIN_RADIUS = 1e-4


def extent(shape) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (3,) metres in the shape frame: the box the cells of ``shape`` tile."""
    if shape.kind == "box":
        h = 0.5 * np.asarray(shape.size, dtype=float)
        return -h, h
    if shape.kind == "cylinder":
        r, length = float(shape.size[0]), float(shape.size[1])
        return np.array([-r, -r, -0.5 * length]), np.array([r, r, 0.5 * length])
    if shape.kind == "sphere":
        r = float(shape.size[0])
        return np.full(3, -r), np.full(3, r)
    v = np.asarray(shape.vertices, dtype=float).reshape(-1, 3)
    return v.min(axis=0), v.max(axis=0)


def cell_sphere(shape, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre (3,) in the shape frame, radius) of a sphere containing the shape's part in the cell [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if shape.kind == "sphere":
        return np.zeros(3), float(shape.size[0])
    if shape.kind == "cylinder":
        r = float(shape.size[0])
        clo, chi = np.maximum(lo, [-r, -r, -np.inf]), np.minimum(hi, [r, r, np.inf])
        centre, radius = 0.5 * (clo + chi), 0.5 * float(np.linalg.norm(chi - clo))
        if lo[0] <= -r and lo[1] <= -r and hi[0] >= r and hi[1] >= r:
            dz = float(hi[2] - lo[2])
            slab = float(np.hypot(r, 0.5 * dz))
            if slab < radius:
                return np.array([0.0, 0.0, 0.5 * (lo[2] + hi[2])]), slab
        return centre, radius
    return 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))


def meets(shape, lo: np.ndarray, hi: np.ndarray) -> bool:
    """False only when the cell [lo, hi] surely holds no point of the shape (module docstring)."""
    if shape.kind == "cylinder":
        r = float(shape.size[0])
        near = np.clip(0.0, lo[:2], hi[:2])  # the cross-section's point nearest the axis
        return bool(near @ near <= r * r * (1 + 1e-12))
    if shape.kind == "mesh":
        v = np.asarray(shape.vertices, dtype=float).reshape(-1, 3)
        tri = v[np.asarray(shape.faces, dtype=np.int64).reshape(-1, 3)]
        tlo, thi = tri.min(axis=1), tri.max(axis=1)
        if np.any(np.all((tlo <= hi) & (thi >= lo), axis=1)):
            return True
        from .cover import mesh_is_closed, signed_distance
        return bool(mesh_is_closed(tri) and signed_distance(shape, (0.5 * (lo + hi))[None])[0] <= 0)
    return True


def split(shape, lo: np.ndarray, hi: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The cell's two halves across the axis (among its longer edges) whose larger child sphere is smallest,
    those that meet the shape;
    [] when the cell is not to be split (a sphere shape, or already below MIN_RADIUS)."""
    if shape.kind == "sphere" or cell_sphere(shape, lo, hi)[1] < MIN_RADIUS:
        return []
    kids = _halves(shape, lo, hi)
    if max(cell_sphere(shape, *k)[1] for k in kids) >= cell_sphere(shape, lo, hi)[1]:
        # a whole-cross-section cylinder slab: its halves' spheres are no smaller; its quarters' are
        kids = [q for k in kids for q in _halves(shape, *k, skip_thin=False)]
    return [k for k in kids if meets(shape, *k)]


def _halves(shape, lo: np.ndarray, hi: np.ndarray, skip_thin: bool = True) -> list[tuple[np.ndarray, np.ndarray]]:
    """The cell's two halves across the axis whose larger child sphere is smallest."""
    edge = hi - lo
    best: tuple[float, list[tuple[np.ndarray, np.ndarray]]] | None = None
    for ax in range(3):
        if skip_thin and edge[ax] < 0.5 * edge.max():
            continue
        mid = 0.5 * (lo[ax] + hi[ax])
        a_hi, b_lo = hi.copy(), lo.copy()
        a_hi[ax], b_lo[ax] = mid, mid
        kids = [(lo.copy(), a_hi), (b_lo, hi.copy())]
        worst = max(cell_sphere(shape, *k)[1] for k in kids)
        if best is None or worst < best[0] - 1e-15:
            best = (worst, kids)
    assert best is not None
    return best[1]


def initial_cells(shape, max_radius: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Cells of ``shape`` whose spheres have radius at most ``max_radius`` metres (or cannot be split)."""
    todo = [extent(shape)]
    out = []
    while todo:
        lo, hi = todo.pop()
        if cell_sphere(shape, lo, hi)[1] <= max_radius:
            out.append((lo, hi))
            continue
        kids = split(shape, lo, hi)
        if not kids:
            out.append((lo, hi))
        todo += kids
        if len(out) + len(todo) > 100_000:
            raise ValueError(f"{shape.kind} on link {shape.link!r}: more than 100000 spheres for a cover radius "
                             f"of {max_radius:g} m")
    return out
