"""Built-in grid sources: binvox files and .npy occupancy arrays."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..binvox import read_binvox
from ..grid import VoxelGrid, grid_memory_limit, load_npy, next_pow2, read_npy
from . import Frame, Place, Source, solid_extent
from .raster import resample_grid


def _placed_extent(occ: np.ndarray, origin, voxel: float, units: float, place: Place):
    """World (lo, hi) of the SOLID voxels of a lattice, placed (the corners of their index bounding box)."""
    ext = solid_extent(occ, origin, voxel)
    if ext is None:
        return None
    lo, hi = np.asarray(ext[0]) * units, np.asarray(ext[1]) * units
    corners = place.apply(np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
                                    for i in (0, 1) for j in (0, 1) for k in (0, 1)]))
    return corners.min(axis=0), corners.max(axis=0)


class BinvoxSource(Source):
    name = "binvox"
    description = "a binvox v1/v2 voxel file (its own frame: translate, scale)"
    suffixes = (".binvox",)
    is_grid = True

    def __init__(self, path: Path) -> None:
        self.path = path
        self._grid: VoxelGrid | None = None
        self._note = ""

    @classmethod
    def parse(cls, c, table, prefix, base_dir, part):  # noqa: ARG003  (signature fixed by Source.parse)
        from ..scenario import _env_path
        return cls(_env_path(c, table[cls.name], f"{prefix}.{cls.name}", base_dir))

    def _read(self) -> VoxelGrid:
        if self._grid is None:
            self._grid, self._note = read_binvox(self.path, memory_limit=grid_memory_limit())
        return self._grid

    def load(self, source=None):  # noqa: ARG002  (signature fixed by Source.load)
        grid = self._read()
        return grid, [f"{self.path}: {self._note}"] if self._note else []

    def native_voxel(self, units):
        return self._read().voxel_size * units

    def extent(self, units, place):
        g = self._read()
        return _placed_extent(g.occupancy, g.translate, g.voxel_size, units, place)

    def rasterize(self, frame: Frame, units: float, place: Place, out: np.ndarray, what: str) -> list[str]:
        g = self._read()
        note = resample_grid(g.occupancy, g.translate, g.voxel_size, units, place, frame, out, what)
        return [f"{what}: {self.path.name}: {g.resolution}^3, {g.solid} SOLID; {note}"]

    @classmethod
    def sniff(cls, path, head):  # noqa: ARG003  (signature fixed by Source.sniff)
        return head.startswith(b"#binvox")

    @classmethod
    def info(cls, path):
        grid, note = read_binvox(path, memory_limit=grid_memory_limit())
        facts: dict[str, Any] = {"format": "binvox", "resolution": grid.resolution, "solid": grid.solid,
                                 "translate": grid.translate.tolist(), "scale": grid.scale,
                                 "voxel_size": grid.voxel_size,
                                 "fill": round(grid.solid / grid.resolution ** 3, 6),
                                 "solid_extent": solid_extent(grid.occupancy, grid.translate, grid.voxel_size)}
        if note:
            facts["note"] = note
        return facts


class NpySource(Source):
    name = "npy"
    description = "a .npy bool/int array [x, y, z] with translate and voxel_size (metres, or units)"
    keys = ("translate", "voxel_size")
    suffixes = (".npy",)
    is_grid = True

    def __init__(self, path: Path, translate, voxel_size: float) -> None:
        self.path, self.translate, self.voxel_size = path, translate, voxel_size
        self._arr: np.ndarray | None = None

    @classmethod
    def parse(cls, c, table, prefix, base_dir, part):  # noqa: ARG003  (signature fixed by Source.parse)
        from ..scenario import _env_path
        path = _env_path(c, table[cls.name], f"{prefix}.npy", base_dir)
        translate = c.coordinate(c.required(table, prefix, "translate"), f"{prefix}.translate")
        voxel_size = c.length(c.required(table, prefix, "voxel_size"), f"{prefix}.voxel_size")
        return cls(path, translate, voxel_size)

    def environment_fields(self):
        return {"path": self.path, "translate": self.translate, "voxel_size": self.voxel_size}

    def load(self, source=None):  # noqa: ARG002  (signature fixed by Source.load)
        grid, note = load_npy(str(self.path), self.translate, self.voxel_size, memory_limit=grid_memory_limit())
        return grid, [f"{self.path}: {note}"] if note else []

    def _read(self) -> np.ndarray:
        if self._arr is None:
            self._arr = read_npy(str(self.path), grid_memory_limit())
        return self._arr

    def native_voxel(self, units):
        return self.voxel_size * units

    def extent(self, units, place):
        return _placed_extent(self._read(), self.translate, self.voxel_size, units, place)

    def rasterize(self, frame, units, place, out, what):
        arr = self._read()
        note = resample_grid(arr, self.translate, self.voxel_size, units, place, frame, out, what)
        return [f"{what}: {self.path.name}: shape {tuple(arr.shape)}, {int(np.count_nonzero(arr))} SOLID; {note}"]

    @classmethod
    def sniff(cls, path, head):  # noqa: ARG003  (signature fixed by Source.sniff)
        return head.startswith(b"\x93NUMPY")

    @classmethod
    def info(cls, path):
        arr = read_npy(str(path))
        side = next_pow2(max(arr.shape))
        return {"format": "npy", "shape": list(arr.shape), "resolution": side,
                "solid": int(np.count_nonzero(arr)), "translate": None, "scale": None, "voxel_size": None,
                "solid_extent_voxels": solid_extent(arr, (0, 0, 0), 1.0),
                "note": "a .npy file carries no frame: the scenario gives translate and voxel_size (the extent "
                        "is in voxels)" + ("" if list(arr.shape) == [side] * 3 else f"; padded to {side}^3 when used")}
