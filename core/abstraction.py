"""The OR-pyramid and the partial octree of abstract voxels (leaves) over a Max grid.

A leaf is an abstract voxel ``(res, index)``: at resolution ``res`` (a power of two
between Base and Max) it covers Max voxels ``index * (max_res // res) + [0, s)``
on each axis. A leaf is SOLID iff any Max voxel inside it is SOLID, so every
collision at Max-res is a collision of the abstraction (over-approximation).
The leaves always partition the cube; refining a leaf replaces it by its 8
children one level finer, with values from the pyramid.
"""

from __future__ import annotations

from typing import NamedTuple
from collections.abc import Iterator

import numpy as np

from .grid import GridError, VoxelGrid, check_memory, is_pow2, or_pool, pool_bytes


class Leaf(NamedTuple):
    res: int                     # Voxel-resolution of this abstract voxel
    index: tuple[int, int, int]  # type: ignore[assignment]  # its [x, y, z] index at that resolution (NamedTuple field named like tuple.index, kept: the public name)


class Abstraction:
    """Working environment: a partial octree from ``base_res`` down to ``max_res``.

    pyramid[r] : (r, r, r) bool for every level r in base..max (pyramid[max] is the Max grid)
    refined[r] : (r, r, r) bool for r in base..max/2: True where the voxel at level r is split
    """

    def __init__(self, max_grid: VoxelGrid, base_res: int) -> None:
        max_res = max_grid.resolution
        if not (is_pow2(base_res) and is_pow2(max_res)):
            raise GridError(f"base {base_res} and max {max_res} must be powers of two")
        if not 1 <= base_res <= max_res:
            raise GridError(f"base {base_res} must be between 1 and max {max_res}")
        self.grid = max_grid
        self.max_res = max_res
        self.base_res = base_res
        self.levels = [base_res << i for i in range((max_res // base_res).bit_length())]
        # the Max grid (held), the coarser pyramid levels and the split bitmaps (r^3 bytes each for
        # r < Max, together < 2 Max^3 / 7) and the largest pooling temporaries, before allocating
        coarse = sum(r ** 3 for r in self.levels[:-1])
        check_memory(max_res ** 3 + 2 * coarse + pool_bytes(max_res, 2),
                     f"the abstraction of the {max_res}^3 Max grid (OR-pyramid and split bitmaps, "
                     f"Base {base_res})")
        self.pyramid: dict[int, np.ndarray] = {max_res: max_grid.occupancy}
        for r in reversed(self.levels[:-1]):
            self.pyramid[r] = or_pool(self.pyramid[2 * r], 2)
        self.refined: dict[int, np.ndarray] = {r: np.zeros((r,) * 3, dtype=bool) for r in self.levels[:-1]}
        self.refinements = 0
        self.log: list[Leaf] = []  # the leaves split, in order (what caches of the leaves follow)

    # ------------------------------------------------------------ queries

    def value(self, leaf: Leaf) -> bool:
        return bool(self.pyramid[leaf.res][leaf.index])

    def is_leaf(self, leaf: Leaf) -> bool:
        r, idx = leaf
        if r not in self.pyramid:
            return False
        if r != self.base_res and not self.refined[r // 2][tuple(i // 2 for i in idx)]:
            return False
        return r == self.max_res or not self.refined[r][idx]

    def leaf_res_of(self, max_idx: np.ndarray) -> np.ndarray:
        """(n, 3) int Max-res indices -> (n,) int resolution of the leaf containing each."""
        max_idx = np.asarray(max_idx, dtype=np.int64).reshape(-1, 3)
        out = np.full(len(max_idx), self.max_res, dtype=np.int64)
        todo = np.ones(len(max_idx), dtype=bool)
        for r in self.levels[:-1]:
            i = max_idx[todo] // (self.max_res // r)
            stop = ~self.refined[r][i[:, 0], i[:, 1], i[:, 2]]
            sel = np.flatnonzero(todo)[stop]
            out[sel] = r
            todo[sel] = False
        return out

    def leaf_of(self, max_idx: tuple[int, int, int]) -> Leaf:
        """The leaf containing one Max-res voxel."""
        r = int(self.leaf_res_of(np.array([max_idx]))[0])
        s = self.max_res // r
        return Leaf(r, tuple(int(v) // s for v in max_idx))  # type: ignore[arg-type]

    def leaves_of(self, max_idx: np.ndarray) -> list[Leaf]:
        """The distinct leaves containing the given (n, 3) Max-res voxels, coarsest first, then by index."""
        max_idx = np.asarray(max_idx, dtype=np.int64).reshape(-1, 3)
        res = self.leaf_res_of(max_idx)
        out = []
        for r in np.unique(res):
            r = int(r)
            idx = max_idx[res == r] // (self.max_res // r)
            flat = np.unique((idx[:, 0] * r + idx[:, 1]) * r + idx[:, 2])  # 1-d keys sort fast
            out += [Leaf(r, (int(k // (r * r)), int(k // r % r), int(k % r))) for k in flat.tolist()]
        return out

    def leaf_values_at(self, max_idx: np.ndarray) -> np.ndarray:
        """(n, 3) Max-res indices -> (n,) bool: the value of the leaf containing each."""
        max_idx = np.asarray(max_idx, dtype=np.int64).reshape(-1, 3)
        res = self.leaf_res_of(max_idx)
        out = np.zeros(len(max_idx), dtype=bool)
        for r in np.unique(res):
            sel = res == r
            i = max_idx[sel] // (self.max_res // int(r))
            out[sel] = self.pyramid[int(r)][i[:, 0], i[:, 1], i[:, 2]]
        return out

    def leaves_by_level(self) -> Iterator[tuple[int, np.ndarray]]:
        """(res, (n, 3) int indices of the leaves at that level), coarsest first."""
        for r in self.levels:
            mask = np.ones((r,) * 3, dtype=bool) if r == self.base_res else \
                np.repeat(np.repeat(np.repeat(self.refined[r // 2], 2, 0), 2, 1), 2, 2)
            if r != self.max_res:
                mask = mask & ~self.refined[r]
            idx = np.argwhere(mask)
            if len(idx):
                yield r, idx

    def counts(self) -> dict[int, int]:
        """Leaves per Voxel-resolution."""
        return {r: len(idx) for r, idx in self.leaves_by_level()}

    @property
    def n_leaves(self) -> int:
        # each split adds 7 leaves to the base's base_res^3
        return self.base_res ** 3 + 7 * self.refinements

    def box(self, leaf: Leaf) -> tuple[list[float], list[float]]:
        """World (min, max) corners of a leaf, metres."""
        return self.grid.box_of(leaf.index, leaf.res)

    def export(self) -> tuple[np.ndarray, np.ndarray]:
        """The abstraction at Max-res: (values (M, M, M) bool, leaf resolution (M, M, M) int)."""
        m = self.max_res
        # values (1 B/voxel) and res (4 B), and per level the upsampled mask, the upsampled pyramid, their
        # AND and the np.repeat intermediates (at most 1 + 1/2 of the full size each): about 10 B/voxel
        check_memory(m ** 3 + 10 * m ** 3, f"the Max-res export of the abstraction ({m}^3, for the figure)")
        values = np.zeros((m,) * 3, dtype=bool)
        res = np.zeros((m,) * 3, dtype=np.int32)
        for r, idx in self.leaves_by_level():
            s = m // r
            lvl = np.zeros((r,) * 3, dtype=bool)
            lvl[idx[:, 0], idx[:, 1], idx[:, 2]] = True
            up = np.repeat(np.repeat(np.repeat(lvl, s, 0), s, 1), s, 2)
            values |= up & np.repeat(np.repeat(np.repeat(self.pyramid[r], s, 0), s, 1), s, 2)
            res[up] = r
        return values, res

    def snapshot(self) -> Snapshot:
        """The current partition, cheaply: a copy of the split bitmaps (about max_res^3 / 7 bytes)."""
        return Snapshot(self, {r: m.copy() for r, m in self.refined.items()}, self.refinements)

    # ------------------------------------------------------------ refinement

    def children(self, leaf: Leaf) -> list[Leaf]:
        r, (i, j, k) = leaf
        return [Leaf(2 * r, (2 * i + a, 2 * j + b, 2 * k + c)) for a in (0, 1) for b in (0, 1) for c in (0, 1)]

    def refine(self, leaf: Leaf) -> list[Leaf]:
        """Split ``leaf`` into its 8 children; returns them. It must be a leaf coarser than Max."""
        if leaf.res >= self.max_res:
            raise ValueError(f"{leaf} is already at Max-resolution {self.max_res}")
        if not self.is_leaf(leaf):
            raise ValueError(f"{leaf} is not a leaf of the current abstraction")
        self.refined[leaf.res][leaf.index] = True
        self.refinements += 1
        self.log.append(leaf)
        return self.children(leaf)

    def solid_to_max(self, leaf: Leaf) -> bool:
        """True when every Max voxel inside ``leaf`` is SOLID (refining it can never free it)."""
        s = self.max_res // leaf.res
        i, j, k = (v * s for v in leaf.index)
        return bool(self.pyramid[self.max_res][i:i + s, j:j + s, k:k + s].all())


class Snapshot:
    """A past partition of an abstraction (``refinements`` splits in); its Max-res export is computed
    only when asked for (``export()``: values and leaf resolution per Max voxel)."""

    def __init__(self, abstraction: Abstraction, refined: dict[int, np.ndarray], refinements: int) -> None:
        self._a, self._refined, self.refinements = abstraction, refined, refinements
        self._export: tuple[np.ndarray, np.ndarray] | None = None

    def export(self) -> tuple[np.ndarray, np.ndarray]:
        if self._export is None:
            self._export = self._compute()
        return self._export

    def _compute(self) -> tuple[np.ndarray, np.ndarray]:
        view = object.__new__(Abstraction)
        view.__dict__.update(self._a.__dict__)
        view.refined, view.refinements = self._refined, self.refinements
        return view.export()
