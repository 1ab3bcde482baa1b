"""Dense voxel grids with their world frame, and the operations that make a Max grid.

Units: metres for the frame; voxel indices are [x, y, z] integers. Voxel
(i, j, k) spans ``translate + [i, i+1] * voxel_size`` on each axis.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from fractions import Fraction
from collections.abc import Sequence

import numpy as np

from .errors import InputError


class GridError(InputError):
    """A grid or grid file is malformed or cannot be used as asked."""


def grid_memory_limit() -> int:
    """Bytes the grids and arrays derived from them may take: $VOXCEGAR_GRID_MEMORY_GB (default 4)."""
    raw = os.environ.get("VOXCEGAR_GRID_MEMORY_GB", "4")
    try:
        gb = float(raw)
        if not (gb > 0 and math.isfinite(gb)):
            raise ValueError
    except ValueError:
        raise GridError(f"environment variable VOXCEGAR_GRID_MEMORY_GB = {raw!r}: must be a positive number") from None
    return int(gb * 2**30)


def size_text(nbytes: float) -> str:
    """Bytes for a message: '8 GiB', '1.5 MiB', '512 bytes'."""
    for unit, f in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if nbytes >= f:
            return f"{nbytes / f:.3g} {unit}"
    return f"{int(nbytes)} bytes"


def check_memory(nbytes: float, what: str, limit: int | None = None) -> None:
    """Refuse, before allocating, ``nbytes`` for ``what`` ("FILE: KEY = VALUE: a 2048^3 grid") over the budget."""
    limit = grid_memory_limit() if limit is None else limit
    if nbytes > limit:
        raise GridError(f"{what} would allocate {size_text(nbytes)}, over the grid memory limit of "
                        f"{size_text(limit)} (VOXCEGAR_GRID_MEMORY_GB)")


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
        check_frame(self.translate, self.scale, occ.shape[0], "grid")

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


# the frames the float geometry handles: a voxel from a nanometre up, a cube within a million km
MIN_VOXEL = 1e-9     # metres
MAX_EXTENT = 1e9     # metres: |translate| and the side


def check_frame(translate: Sequence[float] | np.ndarray, scale: float, resolution: int, where: str,
                translate_key: str = "translate", scale_key: str = "scale") -> None:
    """Refuse a world frame the float geometry cannot use, naming ``where`` (the file) and the key.

    translate (3,) metres, scale (the cube's side) metres, resolution voxels per side. The keys name
    the values as the source spells them (binvox 'scale', a scenario's environment.voxel_size, ...).
    """
    t = np.asarray(translate, dtype=float).reshape(3)
    if not np.all(np.isfinite(t)) or np.abs(t).max() > MAX_EXTENT:
        raise GridError(f"{where}: {translate_key} {t.tolist()}: must be finite and within {MAX_EXTENT:g} m "
                        f"of the origin")
    try:
        side = float(scale)
    except (TypeError, ValueError):
        raise GridError(f"{where}: {scale_key} {scale!r}: not a number") from None
    if not (math.isfinite(side) and 0 < side <= MAX_EXTENT):
        raise GridError(f"{where}: {scale_key}: the cube's side {side!r} m must be positive and at most "
                        f"{MAX_EXTENT:g} m")
    vs = side / resolution
    if not vs >= MIN_VOXEL:
        raise GridError(f"{where}: {scale_key}: the voxel size {vs:.3g} m (side {side!r} m / {resolution}) is "
                        f"below {MIN_VOXEL:g} m, too small for the float geometry")


def is_pow2(n: int) -> bool:
    return n >= 1 and (n & (n - 1)) == 0


def next_pow2(n: int) -> int:
    return 1 << max(0, (int(n) - 1).bit_length())


def pad_to_pow2(occ: np.ndarray, what: str = "padding", memory_limit: int | None = None) -> np.ndarray:
    """Pad an (nx, ny, nz) array with free voxels at the high end to a cube of side 2^k.

    The low corner (and so the world frame's translate and voxel size) is kept. The new cube (side^3
    bytes, besides ``occ``) is refused over the budget first; ``what`` names the source in the message.
    """
    side = next_pow2(max(occ.shape))
    if occ.shape == (side, side, side):
        return occ
    check_memory(occ.size + side ** 3, f"{what}: padding {tuple(occ.shape)} to a {side}^3 cube", memory_limit)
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
        return np.asarray(occ.reshape(m, factor, m, factor, m, factor).any(axis=(1, 3, 5)))
    # a permuted view of a contiguous cube (binvox's x-z-y order): pool it in memory order, which reads it
    # straight through, and permute the (factor^3 times smaller) result back
    order = np.argsort([-st for st in occ.strides], kind="stable")
    if not occ.flags.c_contiguous and occ.transpose(order).flags.c_contiguous:
        return np.ascontiguousarray(or_pool(occ.transpose(order), factor).transpose(np.argsort(order)))
    # halve one axis at a time, slab by slab along x: every temporary is a small slab, so the
    # peak stays near the output's size and no slow multi-axis reduction runs
    m = n // factor
    out = np.empty((m, m, m), dtype=bool)
    rows = _pool_rows(n, factor)
    for i in range(0, n, rows):
        slab = occ[i:i + rows]
        f = factor
        while f > 1:
            # z first: two neighbouring bytes are one uint16, nonzero iff either is (one pass, no strided reads)
            slab = np.ascontiguousarray(slab).view(np.uint16) != 0
            slab = slab[:, 0::2] | slab[:, 1::2]
            slab = slab[0::2] | slab[1::2]
            f //= 2
        out[i // factor:i // factor + len(slab)] = slab
    return out


def _pool_rows(n: int, factor: int) -> int:
    """Input planes per slab of :func:`or_pool` (~16 MB, at least ``factor``)."""
    return max(1, (1 << 24) // (n * n)) * factor


def pool_bytes(n: int, factor: int) -> int:
    """Bytes :func:`or_pool` of an n^3 grid by ``factor`` allocates: the output (twice: a permuted view's is
    permuted back into a copy) and a slab's halvings."""
    if factor == 1:
        return 0
    return 2 * (n // factor) ** 3 + min(n, _pool_rows(n, factor)) * n * n


def reduce_to(grid: VoxelGrid, max_res: int, what: str = "OR-pooling", memory_limit: int | None = None) -> VoxelGrid:
    """The Max grid: ``grid`` OR-pooled to ``max_res`` (a power of two <= its resolution).

    The pooled grid and its temporaries, beside the grid itself, are refused over the budget first.
    """
    if not is_pow2(max_res):
        raise GridError(f"max resolution must be a power of two, got {max_res}")
    if max_res > grid.resolution:
        raise GridError(f"max resolution {max_res} is above the grid's resolution {grid.resolution}")
    n, f = grid.resolution, grid.resolution // max_res
    if f > 1:
        check_memory(n ** 3 + pool_bytes(n, f), f"{what}: pooling the {n}^3 grid to {max_res}^3", memory_limit)
    return VoxelGrid(or_pool(grid.occupancy, f), grid.translate, grid.scale)


def rasterize_boxes(boxes: Sequence[tuple[Sequence[float], Sequence[float]]], translate: Sequence[float],
                    scale: float, resolution: int, what: str = "boxes",
                    memory_limit: int | None = None) -> VoxelGrid:
    """Axis-aligned boxes (min, max corners, metres) -> grid, conservatively.

    A voxel is SOLID iff the closed voxel cube meets a closed box (a face, edge or corner contact
    counts, on the min side as on the max side), decided exactly in rationals of the given floats:
    voxel i spans [t + i s / n, t + (i + 1) s / n] per axis, and meets [lo, hi] iff i + 1 >= u(lo)
    and i <= u(hi), u(x) = (x - t) n / s. ``what`` names the source for the memory budget's message.
    """
    n = resolution
    check_frame(translate, scale, n, what, "bounds.min", "bounds.size")
    check_memory(n ** 3, f"{what}: resolution = {n}: a {n}^3 grid", memory_limit)
    t = [Fraction(float(v)) for v in translate]
    per = Fraction(n) / Fraction(float(scale))  # voxels per metre, exactly
    occ = np.zeros((n,) * 3, dtype=bool)
    for lo, hi in boxes:
        ranges = []
        for a in range(3):
            ulo = (Fraction(float(lo[a])) - t[a]) * per
            uhi = (Fraction(float(hi[a])) - t[a]) * per
            i0 = max(0, math.ceil(ulo) - 1)
            i1 = min(n - 1, math.floor(uhi))
            ranges.append((i0, i1))
        if any(i1 < i0 for i0, i1 in ranges):
            continue
        (x0, x1), (y0, y1), (z0, z1) = ranges
        occ[x0:x1 + 1, y0:y1 + 1, z0:z1 + 1] = True
    return VoxelGrid(occ, np.asarray(translate, dtype=float), float(scale))


def read_npy(path: str, memory_limit: int | None = None) -> np.ndarray:
    """A .npy occupancy array: (nx, ny, nz) bool (integers: non-zero is SOLID), not yet padded.

    The header is read first (the data is memory-mapped): the bool array and the cube it pads to are
    refused over the budget before anything is allocated.
    """
    try:
        mm = np.load(path, allow_pickle=False, mmap_mode="r")
    except (OSError, ValueError) as exc:
        raise GridError(f"{path}: cannot read as .npy: {' '.join(str(exc).split())}") from None
    if not isinstance(mm, np.ndarray):
        raise GridError(f"{path}: cannot read as .npy: not a single array")
    if mm.ndim != 3:
        raise GridError(f"{path}: must be a 3-d array, got shape {mm.shape}")
    if min(mm.shape) == 0:
        raise GridError(f"{path}: shape {mm.shape}: an empty array")
    if mm.dtype != np.bool_ and not np.issubdtype(mm.dtype, np.integer):
        raise GridError(f"{path}: must be bool or integer occupancy, got {mm.dtype}")
    side = next_pow2(max(mm.shape))
    pad = 0 if mm.shape == (side,) * 3 else side ** 3
    what = f"{path}: shape {tuple(mm.shape)}" + (f": as a bool array padded to a {side}^3 cube" if pad else
                                                  ": as a bool array")
    check_memory(mm.size + pad, what, memory_limit)
    # integers: compare page by page from the mapping (no integer copy in memory)
    return np.array(mm, dtype=bool) if mm.dtype == np.bool_ else np.asarray(mm != 0)


def load_npy(path: str, translate: Sequence[float], voxel_size: float,
             memory_limit: int | None = None) -> tuple[VoxelGrid, str]:
    """A boolean .npy array [x, y, z] with a given frame (metres), padded to a 2^k cube.

    Returns the grid and a note ("" or what padding was applied).
    """
    limit = grid_memory_limit() if memory_limit is None else memory_limit
    arr = read_npy(path, limit)
    side = next_pow2(max(arr.shape))
    check_frame(translate, float(voxel_size) * side, side, path, "environment.translate",
                f"environment.voxel_size = {voxel_size!r}")
    padded = pad_to_pow2(arr, f"{path}: shape {tuple(arr.shape)}", limit)
    note = "" if padded is arr else f"padded {arr.shape} to {padded.shape[0]}^3 with free voxels"
    return VoxelGrid(padded, np.asarray(translate, dtype=float), float(voxel_size) * padded.shape[0]), note
