"""Built-in source: OctoMap binary trees (.bt), read by a strict reader written to OctoMap's own source.

Format (OctoMap 1.10, ``AbstractOcTree::readHeader`` and ``OccupancyOcTreeBase::readBinaryNode``): the first
line ``# Octomap OcTree binary file``; header lines ``id OcTree``, ``size N`` (nodes in the tree), ``res R``
(metres), ``data``; then the tree in depth-first preorder, two bytes per inner node: for children 0-3 and
4-7, bits (2i, 2i+1) of the byte (least significant first) are (1, 0) a free leaf, (0, 1) an occupied
leaf, (1, 1) an inner node (its two bytes follow, before the next sibling's), (0, 0) unknown (absent).
Child ``pos`` takes the upper half of its parent on x when ``pos & 1``, on y when ``pos & 2``, on z when
``pos & 4``. The root covers keys [0, 2^16) per axis; key k spans ``[(k - 2^15) res, (k - 2^15 + 1) res]``.

Strict: the header's ``size`` must equal the nodes read, the data must end where the tree ends, no inner
node below depth 15. The pyoctomap binding (the package index's OctoMap) reads the same files; the tests
compare this reader's leaves with it.

Occupancy: the Max grid is the map's resolution, over the cube of the tree's leaves padded to a power of
two (the single form); ``resolution`` coarser than that OR-pools. The octree's leaves are uniform blocks:
they are written block by block (one slice per coarse leaf), never voxel by voxel.
``unknown = "solid"`` (the default, sound): voxels inside the map's cube that no leaf covers are SOLID;
``unknown = "free"``: only occupied leaves are SOLID.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..grid import GridError, VoxelGrid, check_memory, grid_memory_limit, next_pow2, reduce_to
from . import Source, solid_extent
from .raster import resample_grid

_DEPTH = 16
_CENTER = 1 << 15
_MAGIC = b"# Octomap OcTree binary file"


class Tree:
    """Leaves of a .bt file: lo (L, 3) int64 keys of the low corner, size (L,) int64 in leaf cells,
    occupied (L,) bool; res metres; nodes the header's size."""

    def __init__(self, lo, size, occupied, res, nodes) -> None:
        self.lo, self.size, self.occupied, self.res, self.nodes = lo, size, occupied, res, nodes


def _err(path, msg: str) -> GridError:
    return GridError(f"{path}: {msg}")


def read_bt(path: Path, limit: int | None = None) -> Tree:
    limit = grid_memory_limit() if limit is None else limit
    data = Path(path).read_bytes()
    check_memory(len(data) * 40, f"{path}: reading the file", limit)
    if not data.startswith(_MAGIC):
        raise _err(path, "bad header: the first line is not '# Octomap OcTree binary file' (not a .bt file)")
    pos, tid, size, res = 0, None, None, None
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise _err(path, "bad header: no 'data' line")
        try:
            line = data[pos:end].decode("ascii").strip()
        except UnicodeDecodeError:
            raise _err(path, "bad header: non-ASCII bytes before 'data'") from None
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, _, val = line.partition(" ")
        val = val.strip()
        if key == "data":
            break
        try:
            if key == "id":
                tid = val
            elif key == "size":
                size = int(val)
            elif key == "res":
                res = float(val)
            else:
                raise _err(path, f"bad header: unknown keyword {key[:30]!r}")
        except ValueError:
            raise _err(path, f"bad header: {key} {val[:30]!r}: not a number") from None
    if tid != "OcTree":
        raise _err(path, f"bad header: id {tid!r}: only OcTree binary files are read")
    if size is None or size < 0:
        raise _err(path, f"bad header: size {size!r}: missing or negative")
    if res is None or not (math.isfinite(res) and 1e-6 <= res <= 1e3):
        raise _err(path, f"bad header: res {res!r}: must be a finite resolution in metres (1e-6 .. 1e3)")
    body = data[pos:]
    if size == 0:
        if body:
            raise _err(path, f"bad node count: size 0 but {len(body)} data bytes follow")
        z = np.zeros((0, 3), dtype=np.int64)
        return Tree(z, np.zeros(0, np.int64), np.zeros(0, bool), res, 0)
    if len(body) % 2 or len(body) == 0:
        raise _err(path, f"truncated: {len(body)} data bytes (two per inner node)")
    rec = np.frombuffer(body, dtype=np.uint8).reshape(-1, 2)
    r = len(rec)
    # codes[j, pos]: 0 unknown, 1 free leaf, 2 occupied leaf, 3 inner
    bits = np.unpackbits(rec, axis=1, bitorder="little").reshape(r, 2, 4, 2)
    codes = (bits[..., 0] | (bits[..., 1] << 1)).reshape(r, 8)
    inner = [np.flatnonzero(row == 3).tolist() for row in codes]
    corner = np.zeros((r, 3), dtype=np.int64)
    depth = np.zeros(r, dtype=np.int64)
    nxt = 1
    stack = [(0, 0)]  # (record, next child slot in inner[record])
    while stack:
        j, k = stack[-1]
        if k == len(inner[j]):
            stack.pop()
            continue
        stack[-1] = (j, k + 1)
        if nxt >= r:
            raise _err(path, f"truncated: the tree needs more than the {r} inner nodes the data holds")
        d = depth[j] + 1
        if d >= _DEPTH:
            raise _err(path, f"bad tree: an inner node at depth {d} (leaves are at depth {_DEPTH})")
        p = inner[j][k]
        half = 1 << (_DEPTH - d)
        corner[nxt] = corner[j] + half * np.array([p & 1, (p >> 1) & 1, (p >> 2) & 1])
        depth[nxt] = d
        stack.append((nxt, 0))
        nxt += 1
    if nxt != r:
        raise _err(path, f"trailing data: the tree ends after {nxt} inner nodes, {r - nxt} more records follow")
    leaf = (codes == 1) | (codes == 2)
    nodes = 1 + int(np.count_nonzero(codes))
    if nodes != size:
        raise _err(path, f"bad node count: the header says size {size}, the tree has {nodes} nodes")
    jj, pp = np.nonzero(leaf)
    half = (1 << (_DEPTH - depth[jj] - 1)).astype(np.int64)
    off = np.stack([pp & 1, (pp >> 1) & 1, (pp >> 2) & 1], axis=1).astype(np.int64)
    lo = corner[jj] + off * half[:, None]
    return Tree(lo, half, codes[jj, pp] == 2, res, nodes)


def dense(tree: Tree, unknown: str, path, limit: int | None = None) -> tuple[VoxelGrid, list[str]]:
    """The map at its own resolution: the cube of its leaves (side a power of two) -> VoxelGrid."""
    if len(tree.lo) == 0:
        raise _err(path, "the tree has no leaves")
    kmin = tree.lo.min(axis=0)
    kmax = (tree.lo + tree.size[:, None]).max(axis=0)
    side = next_pow2(int((kmax - kmin).max()))
    check_memory(side ** 3, f"{path}: the map's {side}^3 grid at res {tree.res} m", limit)
    occ = np.full((side,) * 3, unknown == "solid", dtype=bool)
    lo = tree.lo - kmin
    for value, sel in ((False, ~tree.occupied), (True, tree.occupied)):
        if unknown == "free" and not value:
            continue
        for s in np.unique(tree.size[sel]):
            m = sel & (tree.size == s)
            c = lo[m]
            if s == 1:
                occ[c[:, 0], c[:, 1], c[:, 2]] = value
            else:
                for x, y, z in c.tolist():   # a coarse leaf is one block
                    occ[x:x + s, y:y + s, z:z + s] = value
    translate = (kmin - _CENTER).astype(float) * tree.res
    notes = [f"{path}: OctoMap res {tree.res} m, {tree.nodes} nodes, {len(tree.lo)} leaves "
             f"({int(tree.occupied.sum())} occupied); the map's cube {side}^3 at its resolution"
             f" (leaves span {int((kmax - kmin).max())} cells, padded to a power of two); unknown = {unknown!r}"]
    return VoxelGrid(occ, translate, side * tree.res), notes


class OctoMapSource(Source):
    name = "octomap"
    description = "an OctoMap .bt file: occupied leaves SOLID; unknown space SOLID (default) or free"
    keys = ("unknown", "resolution")
    part_keys = ("unknown",)
    suffixes = (".bt",)
    is_grid = True

    def __init__(self, path, unknown="solid", resolution=None) -> None:
        self.path, self.unknown, self.resolution = path, unknown, resolution
        self._grid = None

    @classmethod
    def parse(cls, c, table, prefix, base_dir, part):
        from ..scenario import _env_path
        path = _env_path(c, table[cls.name], f"{prefix}.{cls.name}", base_dir)
        if path.suffix.lower() == ".ot":
            raise c.fail(f"{prefix}.{cls.name}", table[cls.name],
                         ".ot (full probabilities) files are not read yet; write the map as .bt "
                         "(octomap's convert_octree, or OcTree.writeBinary)")
        unknown = c.string(table.get("unknown", "solid"), f"{prefix}.unknown")
        if unknown not in ("free", "solid"):
            raise c.fail(f"{prefix}.unknown", unknown, "must be \"solid\" or \"free\"")
        resolution = c.pow2(table["resolution"], f"{prefix}.resolution") if "resolution" in table else None
        return cls(path, unknown, resolution)

    def _read(self):
        if self._grid is None:
            self._grid = dense(read_bt(self.path), self.unknown, self.path)
        return self._grid

    def load(self, source=None):
        grid, notes = self._read()
        if self.resolution is not None and self.resolution < grid.resolution:
            notes = notes + [f"{self.path}: resolution = {self.resolution}: OR-pooled from {grid.resolution}^3"]
            grid = reduce_to(grid, self.resolution, what=f"{self.path}: resolution = {self.resolution}")
        elif self.resolution is not None and self.resolution > grid.resolution:
            raise _err(self.path, f"resolution = {self.resolution}: finer than the map's {grid.resolution}^3 "
                                  f"at its own res {grid.voxel_size} m")
        return grid, notes

    def native_voxel(self, units):
        return self._read()[0].voxel_size * units

    def extent(self, units, place):
        from .grids import _placed_extent
        g = self._read()[0]
        return _placed_extent(g.occupancy, g.translate, g.voxel_size, units, place)

    def rasterize(self, frame, units, place, out, what):
        g, notes = self._read()
        note = resample_grid(g.occupancy, g.translate, g.voxel_size, units, place, frame, out, what)
        return notes + [f"{what}: {note}"]

    @classmethod
    def sniff(cls, path, head):
        return head.startswith(b"# Octomap OcTree")

    @classmethod
    def info(cls, path) -> dict[str, Any]:
        tree = read_bt(path)
        occ = tree.occupied
        lo = (tree.lo[occ] - _CENTER) * tree.res
        hi = (tree.lo[occ] + tree.size[occ, None] - _CENTER) * tree.res
        alo = (tree.lo - _CENTER) * tree.res
        ahi = (tree.lo + tree.size[:, None] - _CENTER) * tree.res
        span = int(((tree.lo + tree.size[:, None]).max(axis=0) - tree.lo.min(axis=0)).max()) if len(tree.lo) else 0
        return {"format": "octomap (.bt)", "res": tree.res, "nodes": tree.nodes, "leaves": int(len(tree.lo)),
                "occupied_leaves": int(occ.sum()),
                "extent": [alo.min(axis=0).tolist(), ahi.max(axis=0).tolist()] if len(tree.lo) else None,
                "solid_extent": [lo.min(axis=0).tolist(), hi.max(axis=0).tolist()] if occ.any() else None,
                "resolution": next_pow2(span) if span else None,
                "note": "solid_extent: the occupied leaves (unknown = \"free\"); with unknown = \"solid\" the whole "
                        "map cube not observed free is SOLID too"}
