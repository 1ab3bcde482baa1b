"""A scenario's [environment] -> the grid it describes, then the Max grid.

Every dense array made here (the grid, its padding, the pooled Max grid) is estimated first and
refused with a GridError over the budget ``grid_memory_limit()`` ($VOXCEGAR_GRID_MEMORY_GB, default 4).
"""

from __future__ import annotations

from typing import TypeVar

from .grid import GridError, VoxelGrid, grid_memory_limit, is_pow2, reduce_to
from .scenario import Environment

_T = TypeVar("_T")

__all__ = ["grid_memory_limit", "load_grid", "split_warnings", "max_grid"]


def load_grid(env: Environment, source: str | None = None) -> tuple[VoxelGrid, list[str]]:
    """The grid as given (its source's own loader: binvox, npy, boxes, mesh, point cloud, OctoMap, a plugin's)
    or the parts composed into one grid, and notes on what was done to it.

    source : the scenario file, for messages about keys of the scenario itself.
    """
    if env.kind == "composed":
        from .sources.compose import compose
        bounds = None if env.bounds_min is None else (env.bounds_min, env.bounds_size)
        return compose(env.parts, bounds, env.resolution, source or "scenario")
    src = env.source
    if src is None:  # an Environment built by hand (older callers): the source from its kind and fields
        src = _legacy_source(env)
    try:
        return src.load(source)
    except GridError:
        raise
    except Exception as exc:  # an exception inside a plugin's loader names the plugin
        from . import plugins
        if plugins.is_builtin(src):
            raise
        raise plugins.failure(src, "load", exc) from exc


def _given(env: Environment, name: str, value: _T | None) -> _T:
    """A field the environment's kind needs (an Environment built by hand may leave it None)."""
    if value is None:
        raise GridError(f"a {env.kind} environment needs {name}; it is not set")
    return value


def _legacy_source(env: Environment):
    from .sources.boxes import BoxesSource
    from .sources.grids import BinvoxSource, NpySource
    from .sources.meshes import MeshSource
    if env.kind == "binvox":
        return BinvoxSource(_given(env, "path", env.path))
    if env.kind == "npy":
        return NpySource(_given(env, "path", env.path), env.translate, _given(env, "voxel_size", env.voxel_size))
    if env.kind == "boxes":
        return BoxesSource(env.boxes, env.box_names, env.bounds_min, env.bounds_size, env.resolution)
    if env.kind == "mesh":
        return MeshSource(env.path, env.units or "m", env.resolution, env.bounds_min, env.bounds_size,
                          True if env.fill is None else env.fill)
    raise GridError(f"unknown environment kind {env.kind!r}")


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
