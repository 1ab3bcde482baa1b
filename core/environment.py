"""A scenario's [environment] -> the grid it describes, then the Max grid.

Every dense array made here (the grid, its padding, the pooled Max grid) is estimated first and
refused with a GridError over the budget ``grid_memory_limit()`` ($VOXCEGAR_GRID_MEMORY_GB, default 4).
"""

from __future__ import annotations

from .binvox import read_binvox
from .grid import GridError, VoxelGrid, grid_memory_limit, is_pow2, load_npy, rasterize_boxes, reduce_to
from .scenario import Environment

__all__ = ["grid_memory_limit", "load_grid", "split_warnings", "max_grid"]


def load_grid(env: Environment, source: str | None = None) -> tuple[VoxelGrid, list[str]]:
    """The grid as given (binvox, npy, rasterised boxes or a voxelised mesh) and notes on what was done to it.

    source : the scenario file, for messages about keys of the scenario itself (boxes).
    """
    notes: list[str] = []
    limit = grid_memory_limit()
    if env.kind == "binvox":
        grid, note = read_binvox(env.path, memory_limit=limit)
    elif env.kind == "npy":
        grid, note = load_npy(str(env.path), env.translate, env.voxel_size, memory_limit=limit)
    elif env.kind == "boxes":
        what = f"{source}: environment" if source else "environment"
        grid = rasterize_boxes(env.boxes, env.bounds_min, env.bounds_size, env.resolution, what=what,
                               memory_limit=limit)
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
    return reduce_to(grid, max_res, what=f"{source}: verify.max = {max_res}"), notes
