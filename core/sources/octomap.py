"""Built-in source: OctoMap trees (.bt binary, .ot full), read by strict readers written to OctoMap's own source.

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

``.ot`` (``AbstractOcTree::write``): first line ``# Octomap OcTree file``, the same header, then every node
in preorder as a float32 log-odds and one byte of child-exists bits (``OcTreeDataNode::writeData``,
``OcTreeBaseImpl::writeNodesRecurs``); see :func:`read_ot`. A leaf is occupied when its probability
``1 / (1 + exp(-l))`` is at least ``occupancy_threshold`` (default 0.5, OctoMap's; the file stores none).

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
from . import Source, header_lines
from .raster import resample_grid

_DEPTH = 16
_CENTER = 1 << 15
_MAGIC = b"# Octomap OcTree binary file"
_MAGIC_OT = b"# Octomap OcTree file"


class Tree:
    """Leaves of a .bt or .ot file: lo (L, 3) int64 keys of the low corner, size (L,) int64 in leaf cells,
    occupied (L,) bool; res metres; nodes the header's size; logodds (L,) float32 for a .ot (else None) and
    threshold the occupancy probability ``occupied`` was decided at (a .ot; None for a .bt)."""

    def __init__(self, lo, size, occupied, res, nodes, logodds=None, threshold=None) -> None:
        self.lo, self.size, self.occupied, self.res, self.nodes = lo, size, occupied, res, nodes
        self.logodds, self.threshold = logodds, threshold


def _err(path, msg: str) -> GridError:
    return GridError(f"{path}: {msg}")


def _header(path, data: bytes, magic: bytes, what: str) -> tuple[int, float, bytes]:
    """The header both formats share (``AbstractOcTree::readHeader``, strict): -> (size, res, body)."""
    if not data.startswith(magic):
        other = {_MAGIC: ".bt", _MAGIC_OT: ".ot"}
        hint = next((f": it is a {w} file (name it {w})" for m, w in other.items() if m != magic
                     and data.startswith(m)), f" (not a {what} file)")
        raise _err(path, f"bad header: the first line is not {magic.decode()!r}{hint}")
    tid, size, res, body = None, None, None, b""
    for line, pos in header_lines(data, _err(path, "bad header: no 'data' line"),
                                  lambda _raw: _err(path, "bad header: non-ASCII bytes before 'data'")):
        key, _, val = line.partition(" ")
        val = val.strip()
        if key == "data":
            body = data[pos:]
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
        raise _err(path, f"bad header: id {tid!r}: only OcTree {what} files are read")
    if size is None or size < 0:
        raise _err(path, f"bad header: size {size!r}: missing or negative")
    if res is None or not (math.isfinite(res) and 1e-6 <= res <= 1e3):
        raise _err(path, f"bad header: res {res!r}: must be a finite resolution in metres (1e-6 .. 1e3)")
    return size, res, body


def _open(path: Path, magic: bytes, what: str, limit: int | None) -> tuple[int, float, bytes]:
    """Read a .bt or .ot file (within the memory budget) and its header -> (size, res, body); a size-0 tree
    must have no body."""
    limit = grid_memory_limit() if limit is None else limit
    data = Path(path).read_bytes()
    check_memory(len(data) * 40, f"{path}: reading the file", limit)
    size, res, body = _header(path, data, magic, what)
    if size == 0 and body:
        raise _err(path, f"bad node count: size 0 but {len(body)} data bytes follow")
    return size, res, body


def _empty(res: float, logodds: np.ndarray | None = None, threshold: float | None = None) -> Tree:
    """The tree of a size-0 file: no leaves."""
    return Tree(np.zeros((0, 3), dtype=np.int64), np.zeros(0, np.int64), np.zeros(0, bool), res, 0,
                logodds, threshold)


def read_bt(path: Path, limit: int | None = None) -> Tree:
    size, res, body = _open(path, _MAGIC, ".bt", limit)
    if size == 0:
        return _empty(res)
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


def occupied_at(logodds: np.ndarray, threshold: float) -> np.ndarray:
    """(L,) float32 log-odds -> (L,) bool: occupied when the probability 1 / (1 + exp(-l)) >= threshold.

    Decided conservatively over the three ways to round it: OctoMap's own test (``l >= logodds(t)`` with the
    threshold's log-odds rounded to float32, ``isNodeOccupied`` after ``setOccupancyThres``), the same in
    float64, and the probability in float64. A leaf any of them calls occupied is occupied, so no leaf the
    library calls occupied is free here.
    """
    t = float(threshold)
    l64 = math.log(t / (1.0 - t))
    cut = min(l64, float(np.float32(l64)))
    lo = np.asarray(logodds, dtype=np.float64)
    with np.errstate(over="ignore"):
        prob = 1.0 / (1.0 + np.exp(-lo))
    return (lo >= cut) | (prob >= t)


# the set bits (child positions, ascending) of each children byte
_KIDS = [tuple(i for i in range(8) if b >> i & 1) for b in range(256)]


def read_ot(path: Path, threshold: float = 0.5, limit: int | None = None) -> Tree:
    """A .ot file (``AbstractOcTree::write``: the header, then ``OcTreeBaseImpl::writeNodesRecurs``: every
    node in depth-first preorder as its float32 log-odds (little-endian, as written on x86/ARM) and one byte
    whose bit i says child i exists, its children's records following in order).

    Strict: exactly ``size`` records of 5 bytes, the tree ending with the last one, no child below depth 16,
    every value finite. A node without children is a leaf; its occupancy is ``occupied_at(l, threshold)``.
    """
    size, res, body = _open(path, _MAGIC_OT, ".ot", limit)
    if size == 0:
        return _empty(res, np.zeros(0, np.float32), threshold)
    if len(body) < 5 * size:
        raise _err(path, f"truncated: the header says size {size} (5 bytes per node), the data holds "
                         f"{len(body)} bytes")
    if len(body) > 5 * size:
        raise _err(path, f"trailing data: the header says size {size} (5 bytes per node), the data holds "
                         f"{len(body)} bytes")
    rec = np.frombuffer(body, dtype=np.uint8).reshape(size, 5)
    values = rec[:, :4].copy().view("<f4").reshape(size)
    bad = np.flatnonzero(~np.isfinite(values))
    if len(bad):
        raise _err(path, f"bad node value: node {int(bad[0])} has log-odds {float(values[bad[0]])!r} "
                         f"(must be finite)")
    kids = rec[:, 4].tolist()
    cx, cy, cz, dep = [0] * size, [0] * size, [0] * size, [0] * size
    nxt = 1
    stack = [(0, _KIDS[kids[0]], 0)]  # (node, its child positions, next slot)
    while stack:
        j, ks, k = stack[-1]
        if k == len(ks):
            stack.pop()
            continue
        stack[-1] = (j, ks, k + 1)
        if nxt >= size:
            raise _err(path, f"bad node count: the tree needs more than the header's size {size} nodes")
        d = dep[j] + 1
        if d > _DEPTH:
            raise _err(path, f"bad tree: a node at depth {d} (leaves are at depth {_DEPTH} at most)")
        p = ks[k]
        half = 1 << (_DEPTH - d)
        cx[nxt] = cx[j] + half * (p & 1)
        cy[nxt] = cy[j] + half * (p >> 1 & 1)
        cz[nxt] = cz[j] + half * (p >> 2 & 1)
        dep[nxt] = d
        if kids[nxt]:
            stack.append((nxt, _KIDS[kids[nxt]], 0))
        nxt += 1
    if nxt != size:
        raise _err(path, f"bad node count: the tree ends after {nxt} nodes, the header says size {size}")
    corner = np.stack([np.asarray(cx), np.asarray(cy), np.asarray(cz)], axis=1).astype(np.int64)
    depth = np.asarray(dep, dtype=np.int64)
    leaf = rec[:, 4] == 0
    logodds = values[leaf]
    return Tree(corner[leaf], (1 << (_DEPTH - depth[leaf])).astype(np.int64), occupied_at(logodds, threshold),
                res, size, logodds, threshold)


def read_octree(path: Path, threshold: float | None = None, limit: int | None = None) -> Tree:
    """A .ot (by its suffix; ``threshold`` default 0.5) or a .bt file (anything else; no threshold)."""
    if Path(path).suffix.lower() == ".ot":
        return read_ot(path, 0.5 if threshold is None else threshold, limit)
    if threshold is not None:
        raise _err(path, "occupancy_threshold: only for .ot files (a .bt stores occupied or free, not a "
                         "probability)")
    return read_bt(path, limit)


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
    description = ("an OctoMap .bt or .ot file: occupied leaves SOLID (.ot: probability >= occupancy_threshold); "
                   "unknown space SOLID (default) or free")
    keys = ("unknown", "resolution", "occupancy_threshold")
    part_keys = ("unknown", "occupancy_threshold")
    suffixes = (".bt", ".ot")
    is_grid = True

    def __init__(self, path, unknown="solid", resolution=None, threshold=None) -> None:
        self.path, self.unknown, self.resolution, self.threshold = path, unknown, resolution, threshold
        self._grid = None

    @classmethod
    def parse(cls, c, table, prefix, base_dir, part):  # noqa: ARG003  (signature fixed by Source.parse)
        from ..scenario import _env_path
        path = _env_path(c, table[cls.name], f"{prefix}.{cls.name}", base_dir)
        unknown = c.string(table.get("unknown", "solid"), f"{prefix}.unknown")
        if unknown not in ("free", "solid"):
            raise c.fail(f"{prefix}.unknown", unknown, "must be \"solid\" or \"free\"")
        resolution = c.pow2(table["resolution"], f"{prefix}.resolution") if "resolution" in table else None
        threshold = None
        if "occupancy_threshold" in table:
            key = f"{prefix}.occupancy_threshold"
            threshold = c.number(table["occupancy_threshold"], key)
            if not 0.0 < threshold < 1.0:
                raise c.fail(key, table["occupancy_threshold"], "must be a probability strictly between 0 and 1")
            if path.suffix.lower() != ".ot":
                raise c.fail(key, table["occupancy_threshold"],
                             f"only for .ot files (probabilities); {path.name} is a .bt (occupied or free only)")
        return cls(path, unknown, resolution, threshold)

    def _read(self):
        if self._grid is None:
            tree = read_octree(self.path, self.threshold)
            grid, notes = dense(tree, self.unknown, self.path)
            if tree.threshold is not None:
                notes = notes + [f"{self.path}: .ot leaves occupied at probability >= {tree.threshold:g} "
                                 f"(log-odds >= {math.log(tree.threshold / (1 - tree.threshold)):.6g})"]
            self._grid = grid, notes
        return self._grid

    def load(self, source=None):  # noqa: ARG002  (signature fixed by Source.load)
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
    def sniff(cls, path, head):  # noqa: ARG003  (signature fixed by Source.sniff)
        return head.startswith(b"# Octomap OcTree")

    @classmethod
    def info(cls, path) -> dict[str, Any]:
        tree = read_octree(path)
        occ = tree.occupied
        lo = (tree.lo[occ] - _CENTER) * tree.res
        hi = (tree.lo[occ] + tree.size[occ, None] - _CENTER) * tree.res
        alo = (tree.lo - _CENTER) * tree.res
        ahi = (tree.lo + tree.size[:, None] - _CENTER) * tree.res
        span = int(((tree.lo + tree.size[:, None]).max(axis=0) - tree.lo.min(axis=0)).max()) if len(tree.lo) else 0
        out = {"format": "octomap (.ot)" if tree.threshold is not None else "octomap (.bt)", "res": tree.res,
               "nodes": tree.nodes, "leaves": int(len(tree.lo)), "occupied_leaves": int(occ.sum()),
               "extent": [alo.min(axis=0).tolist(), ahi.max(axis=0).tolist()] if len(tree.lo) else None,
               "solid_extent": [lo.min(axis=0).tolist(), hi.max(axis=0).tolist()] if occ.any() else None,
               "resolution": next_pow2(span) if span else None,
               "note": "solid_extent: the occupied leaves (unknown = \"free\"); with unknown = \"solid\" the whole "
                       "map cube not observed free is SOLID too"}
        if tree.threshold is not None:
            out["occupancy_threshold"] = tree.threshold
        return out
