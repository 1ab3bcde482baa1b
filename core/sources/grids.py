"""Built-in grid sources: binvox files and .npy occupancy arrays."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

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


class _LatticeSource(Source):
    """A grid file: one voxel lattice in its own frame, placed and resampled as a whole; sniffed by ``magic``."""

    is_grid = True
    magic: ClassVar[bytes] = b""  # the file's first bytes
    path: Path

    def _lattice(self) -> tuple[np.ndarray, Sequence[float] | np.ndarray, float]:
        """(occupancy (a, b, c) bool, origin (3,) and voxel edge in source units) of the file, read once."""
        raise NotImplementedError

    def _summary(self) -> str:
        """What the file holds, for the rasterize note."""
        raise NotImplementedError

    def extent(self, units: float, place: Place) -> tuple[np.ndarray, np.ndarray] | None:
        occ, origin, voxel = self._lattice()
        return _placed_extent(occ, origin, voxel, units, place)

    def rasterize(self, frame: Frame, units: float, place: Place, out: np.ndarray, what: str) -> list[str]:
        occ, origin, voxel = self._lattice()
        note = resample_grid(occ, origin, voxel, units, place, frame, out, what)
        return [f"{what}: {self.path.name}: {self._summary()}; {note}"]

    @classmethod
    def sniff(cls, path: Path, head: bytes) -> bool:  # noqa: ARG003  (signature fixed by Source.sniff)
        return head.startswith(cls.magic)


class BinvoxSource(_LatticeSource):
    name = "binvox"
    description = "a binvox v1/v2 voxel file (its own frame: translate, scale)"
    suffixes = (".binvox",)
    magic = b"#binvox"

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

    def _lattice(self):
        g = self._read()
        return g.occupancy, g.translate, g.voxel_size

    def _summary(self):
        g = self._read()
        return f"{g.resolution}^3, {g.solid} SOLID"

    @classmethod
    def info(cls, path: Path) -> dict[str, Any]:
        grid, note = read_binvox(path, memory_limit=grid_memory_limit())
        facts: dict[str, Any] = {"format": "binvox", "resolution": grid.resolution, "solid": grid.solid,
                                 "translate": grid.translate.tolist(), "scale": grid.scale,
                                 "voxel_size": grid.voxel_size,
                                 "fill": round(grid.solid / grid.resolution ** 3, 6),
                                 "solid_extent": solid_extent(grid.occupancy, grid.translate, grid.voxel_size)}
        if note:
            facts["note"] = note
        return facts


class NpySource(_LatticeSource):
    name = "npy"
    description = "a .npy bool/int array [x, y, z] with translate and voxel_size (metres, or units)"
    keys = ("translate", "voxel_size")
    suffixes = (".npy",)
    magic = b"\x93NUMPY"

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

    def _lattice(self):
        return self._read(), self.translate, self.voxel_size

    def _summary(self):
        arr = self._read()
        return f"shape {tuple(arr.shape)}, {int(np.count_nonzero(arr))} SOLID"

    @classmethod
    def info(cls, path):
        arr = read_npy(str(path))
        side = next_pow2(max(arr.shape))
        return {"format": "npy", "shape": list(arr.shape), "resolution": side,
                "solid": int(np.count_nonzero(arr)), "translate": None, "scale": None, "voxel_size": None,
                "solid_extent_voxels": solid_extent(arr, (0, 0, 0), 1.0),
                "note": "a .npy file carries no frame: the scenario gives translate and voxel_size (the extent "
                        "is in voxels)" + ("" if list(arr.shape) == [side] * 3 else f"; padded to {side}^3 when used")}
