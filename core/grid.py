"""Dense voxel grids with their world frame, and the operations that make a Max grid.

Units: metres for the frame; voxel indices are [x, y, z] integers. Voxel
(i, j, k) spans ``translate + [i, i+1] * voxel_size`` on each axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


class GridError(ValueError):
    """A grid or grid file is malformed or cannot be used as asked."""


@dataclass
class VoxelGrid:
    """Cubic boolean occupancy with a world frame.

    occupancy : (n, n, n) bool, indexed [x, y, z]; may be a non-contiguous view
    translate : (3,) float, metres, the minimum corner of the cube
    scale     : float, metres, the side of the cube
    """

    occupancy: np.ndarray
    translate: np.ndarray
    scale: float

    def __post_init__(self) -> None:
        occ = self.occupancy
        if occ.ndim != 3 or len(set(occ.shape)) != 1:
            raise GridError(f"occupancy must be a cube (n, n, n), got shape {occ.shape}")
        if occ.dtype != np.bool_:
            raise GridError(f"occupancy must be bool, got {occ.dtype}")
        self.translate = np.asarray(self.translate, dtype=float).reshape(3)
        if not np.all(np.isfinite(self.translate)):
            raise GridError(f"translate must be finite, got {self.translate.tolist()}")
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise GridError(f"scale must be positive, got {self.scale}")

    @property
    def resolution(self) -> int:
        return int(self.occupancy.shape[0])

    @property
    def voxel_size(self) -> float:
        """Metres per voxel edge."""
        return self.scale / self.resolution

    @property
    def solid(self) -> int:
        return int(np.count_nonzero(self.occupancy))

    def box_of(self, index: Sequence[int], resolution: int | None = None) -> tuple[list[float], list[float]]:
        """World (min, max) corners of voxel ``index`` at ``resolution`` (default: this grid's)."""
        r = self.resolution if resolution is None else resolution
        vs = self.scale / r
        lo = self.translate + np.asarray(index, dtype=float) * vs
        return lo.tolist(), (lo + vs).tolist()


def is_pow2(n: int) -> bool:
    return n >= 1 and (n & (n - 1)) == 0


def next_pow2(n: int) -> int:
    return 1 << max(0, (int(n) - 1).bit_length())


def pad_to_pow2(occ: np.ndarray) -> np.ndarray:
    """Pad an (nx, ny, nz) array with free voxels at the high end to a cube of side 2^k.

    The low corner (and so the world frame's translate and voxel size) is kept.
    """
    side = next_pow2(max(occ.shape))
    if occ.shape == (side, side, side):
        return occ
    out = np.zeros((side, side, side), dtype=bool)
    out[: occ.shape[0], : occ.shape[1], : occ.shape[2]] = occ
    return out


def or_pool(occ: np.ndarray, factor: int) -> np.ndarray:
    """(n, n, n) bool -> (n/f, n/f, n/f): a coarse voxel is SOLID iff any voxel inside is."""
    n = occ.shape[0]
    if factor == 1:
        return occ
    if n % factor:
        raise GridError(f"cannot pool resolution {n} by {factor}")
    if not is_pow2(factor):
        m = n // factor
        return occ.reshape(m, factor, m, factor, m, factor).any(axis=(1, 3, 5))
    # halve one axis at a time, slab by slab along x: every temporary is a small slab, so the
    # peak stays near the output's size and no slow multi-axis reduction runs
    m = n // factor
    out = np.empty((m, m, m), dtype=bool)
    rows = max(1, (1 << 24) // (n * n)) * factor  # input planes per slab (~16 MB)
    for i in range(0, n, rows):
        slab = occ[i:i + rows]
        f = factor
        while f > 1:
            slab = slab[0::2] | slab[1::2]
            slab = slab[:, 0::2] | slab[:, 1::2]
            slab = slab[:, :, 0::2] | slab[:, :, 1::2]
            f //= 2
        out[i // factor:i // factor + len(slab)] = slab
    return out


def reduce_to(grid: VoxelGrid, max_res: int) -> VoxelGrid:
    """The Max grid: ``grid`` OR-pooled to ``max_res`` (a power of two <= its resolution)."""
    if not is_pow2(max_res):
        raise GridError(f"max resolution must be a power of two, got {max_res}")
    if max_res > grid.resolution:
        raise GridError(f"max resolution {max_res} is above the grid's resolution {grid.resolution}")
    return VoxelGrid(or_pool(grid.occupancy, grid.resolution // max_res), grid.translate, grid.scale)


def rasterize_boxes(boxes: Sequence[tuple[Sequence[float], Sequence[float]]], translate: Sequence[float],
                    scale: float, resolution: int) -> VoxelGrid:
    """Axis-aligned boxes (min, max corners, metres) -> grid, conservatively.

    Every voxel that a box overlaps, even on a face or an edge, is SOLID, so the
    grid over-approximates the boxes.
    """
    t = np.asarray(translate, dtype=float)
    vs = scale / resolution
    occ = np.zeros((resolution,) * 3, dtype=bool)
    for lo, hi in boxes:
        lo_i = np.floor((np.asarray(lo, dtype=float) - t) / vs).astype(int)
        hi_i = np.floor((np.asarray(hi, dtype=float) - t) / vs).astype(int)
        lo_i = np.clip(lo_i, 0, resolution)
        hi_i = np.clip(hi_i, -1, resolution - 1)
        if np.any(hi_i < lo_i):
            continue
        occ[lo_i[0]:hi_i[0] + 1, lo_i[1]:hi_i[1] + 1, lo_i[2]:hi_i[2] + 1] = True
    return VoxelGrid(occ, t, float(scale))


def read_npy(path: str) -> np.ndarray:
    """A .npy occupancy array: (nx, ny, nz) bool (integers: non-zero is SOLID), not yet padded."""
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise GridError(f"{path}: cannot read as .npy: {exc}") from None
    if arr.ndim != 3:
        raise GridError(f"{path}: must be a 3-d array, got shape {arr.shape}")
    if arr.dtype != np.bool_:
        if not np.issubdtype(arr.dtype, np.integer):
            raise GridError(f"{path}: must be bool or integer occupancy, got {arr.dtype}")
        arr = arr != 0
    return arr


def load_npy(path: str, translate: Sequence[float], voxel_size: float) -> tuple[VoxelGrid, str]:
    """A boolean .npy array [x, y, z] with a given frame (metres), padded to a 2^k cube.

    Returns the grid and a note ("" or what padding was applied).
    """
    arr = read_npy(path)
    padded = pad_to_pow2(arr)
    note = "" if padded is arr else f"padded {arr.shape} to {padded.shape[0]}^3 with free voxels"
    return VoxelGrid(padded, np.asarray(translate, dtype=float), float(voxel_size) * padded.shape[0]), note
