"""A scenario's [environment] -> the grid it describes, then the Max grid."""

from __future__ import annotations

import os

from .binvox import read_binvox
from .grid import GridError, VoxelGrid, is_pow2, load_npy, rasterize_boxes, reduce_to
from .scenario import Environment


def grid_memory_limit() -> int:
    """Bytes a dense grid may take: $VOXCEGAR_GRID_MEMORY_GB (default 4), refused before allocating."""
    raw = os.environ.get("VOXCEGAR_GRID_MEMORY_GB", "4")
    try:
        gb = float(raw)
        if not gb > 0:
            raise ValueError
    except ValueError:
        raise GridError(f"environment variable VOXCEGAR_GRID_MEMORY_GB = {raw!r}: must be a positive number") from None
    return int(gb * 2**30)


def load_grid(env: Environment) -> tuple[VoxelGrid, list[str]]:
    """The grid as given (binvox, npy, rasterised boxes or a voxelised mesh) and notes on what was done to it."""
    notes: list[str] = []
    if env.kind == "binvox":
        grid, note = read_binvox(env.path, memory_limit=grid_memory_limit())
    elif env.kind == "npy":
        grid, note = load_npy(str(env.path), env.translate, env.voxel_size)
    elif env.kind == "boxes":
        grid = rasterize_boxes(env.boxes, env.bounds_min, env.bounds_size, env.resolution)
        note = ""
    elif env.kind == "mesh":
        from .mesh import voxelize_mesh  # trimesh is imported only for mesh environments
        grid, mesh_notes = voxelize_mesh(env.path, env.units or "m", env.resolution, env.bounds_min,
                                         env.bounds_size, True if env.fill is None else env.fill)
        notes.extend(f"{env.path}: {n}" for n in mesh_notes)
        note = ""
    else:  # the scenario parser admits no other kind
        raise GridError(f"unknown environment kind {env.kind!r}")
    if note:
        notes.append(f"{env.path}: {note}" if env.path else note)
    return grid, notes


def split_warnings(notes: list[str]) -> tuple[list[str], list[str]]:
    """Separate notes that are warnings ("warning: ...", possibly after a "path: " prefix)."""
    plain, warnings = [], []
    for n in notes:
        head, sep, rest = n.partition("warning: ")
        if sep and (head == "" or head.endswith(": ")):
            warnings.append(head + rest)
        else:
            plain.append(n)
    return plain, warnings


def max_grid(grid: VoxelGrid, max_res: int | None, source: str) -> tuple[VoxelGrid, list[str]]:
    """The Max grid: ``grid`` OR-pooled to ``max_res`` (None = the grid's own resolution)."""
    if max_res is None:
        return grid, []
    if not is_pow2(max_res):
        raise GridError(f"{source}: verify.max = {max_res}: must be a power of two")
    if max_res > grid.resolution:
        raise GridError(f"{source}: verify.max = {max_res}: above the grid's resolution {grid.resolution}")
    notes = [f"grid {grid.resolution}^3 reduced to Max {max_res}^3 by OR-pooling"] if max_res < grid.resolution else []
    return reduce_to(grid, max_res), notes
