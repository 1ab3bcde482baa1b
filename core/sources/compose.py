"""Composition: the union of placed parts, each rasterised conservatively into one common grid."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..grid import GridError, VoxelGrid, check_frame, check_memory, next_pow2
from . import Frame, Place, as_point


@dataclass
class Part:
    """One ``[[environment.part]]``: its source, metres per source unit, placement and dotted key."""

    source: Any
    units: float
    place: Place
    key: str


def compose(parts: list[Part], bounds: tuple | None, resolution: int | None, file: str
            ) -> tuple[VoxelGrid, list[str]]:
    """The union of the parts in the frame ``bounds`` = (min (3,), size) metres at ``resolution``.

    Defaults: bounds = the union of the parts' placed extents made a cube (padded by one voxel each side);
    resolution = from the finest grid part (its voxel or finer; a grid part then keeps its lattice when the
    bounds are defaulted too), else required.
    """
    notes: list[str] = []
    if resolution is None:
        grids = [(p.source.native_voxel(p.units), p) for p in parts if p.source.is_grid]
        if not grids:
            raise GridError(f"{file}: environment.resolution: missing (required when no part is a voxel grid)")
        vs, gp = min(grids, key=lambda g: g[0])
        if bounds is None:
            lo, hi = _union(parts, file)
            side = float((hi - lo).max())
            cells = max(1, math.ceil(side / vs - 1e-9))
            resolution = next_pow2(cells + 2)
            # keep the finest grid part on its lattice: start a whole number of its voxels below the union
            g0 = gp.source.extent(gp.units, gp.place)[0] if gp.place.perm is not None else lo
            start = g0 - np.ceil((g0 - lo) / vs + 1e-9) * vs - vs
            bounds = (tuple(start.tolist()), resolution * vs)
            notes.append(f"environment: bounds and resolution from {gp.key}: {resolution}^3 of its "
                         f"{vs:.4g} m voxels from {_fmt(start)}")
        else:
            resolution = next_pow2(max(1, math.ceil(bounds[1] / vs - 1e-9)))
            notes.append(f"environment: resolution {resolution} from {gp.key} (voxel {vs:.4g} m or finer)")
    if bounds is None:
        lo, hi = _union(parts, file)
        extent = float((hi - lo).max())
        if not extent > 0:
            extent = 1e-3
        size = extent * resolution / max(1, resolution - 2)
        start = (lo + hi) / 2 - size / 2
        bounds = (tuple(start.tolist()), size)
        notes.append(f"environment: bounds: the parts' union made a cube of side {size:.6g} m from "
                     f"{_fmt(start)}, padded by one voxel")
    check_frame(bounds[0], bounds[1], resolution, file, "environment.bounds.min", "environment.bounds.size")
    n = resolution
    check_memory(n ** 3, f"{file}: environment.resolution = {n}: a {n}^3 grid")
    frame = Frame(as_point(bounds[0]), float(bounds[1]), n)
    out = np.zeros((n, n, n), dtype=bool)
    for p in parts:
        notes.extend(p.source.rasterize(frame, p.units, p.place, out, f"{file}: {p.key}"))
    notes.append(f"composed {len(parts)} part(s) into {n}^3 (voxel {frame.voxel:.4g} m): "
                 f"{int(np.count_nonzero(out))} SOLID")
    return VoxelGrid(out, np.asarray(frame.translate), frame.size), notes


def _union(parts: list[Part], file: str):
    exts = [e for e in (p.source.extent(p.units, p.place) for p in parts) if e is not None]
    if not exts:
        raise GridError(f"{file}: environment: no part has anything SOLID; give environment.bounds")
    return np.min([e[0] for e in exts], axis=0), np.max([e[1] for e in exts], axis=0)


def _fmt(v) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in np.asarray(v).tolist()) + "]"
