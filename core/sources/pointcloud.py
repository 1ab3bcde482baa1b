"""Built-in source: point clouds (PCD ascii / binary / binary_compressed, PLY, XYZ text).

Readers are strict: a bad header, a wrong count, a truncated body, a compressed block that does not
decompress to its stated size is a GridError (one line naming the file and what is wrong). NaN and
infinite points are skipped and counted in the notes.

Occupancy (conservative):
- ``margin`` (metres, default one Max voxel): each point stands for an uncertain surface; every voxel whose
  closed cube meets the cube [p - margin, p + margin] (which contains the ball of radius margin) is SOLID.
- ``unknown = "free"`` (default): the rest is free. ``unknown = "solid"``: only voxels the sensor has seen
  to be empty are free. Rays are cast from the sensor origin (the PCD ``VIEWPOINT``, or ``origin``, in the
  cloud's frame) to every point; a voxel is free only if some ray passes through its interior strictly
  before the ray's hit (samples along the ray every half voxel, each counted only when it lies at least
  1e-6 voxel inside a voxel, so float rounding cannot credit a neighbour the ray does not enter), and
  never contains a point (the margin marks every voxel within margin of a point SOLID, and SOLID wins).
  Every other voxel of the common grid is SOLID. Skipping samples can only leave more SOLID.
  The sensor model assumed: a ray that passes through a voxel shows the voxel empty (as OctoMap assumes).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..grid import GridError, check_memory, grid_memory_limit
from . import Frame, Place, Source, header_lines
from .raster import mark_aabbs, slack

_PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "<u1", ("U", 2): "<u2", ("U", 4): "<u4",
              ("U", 8): "<u8", ("I", 1): "<i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8"}
_PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")


class Cloud:
    """points : (N, 3) float64 finite, source units; origin : (3,) the sensor origin; skipped: non-finite."""

    def __init__(self, points: np.ndarray, origin, skipped: int, fmt: str, total: int) -> None:
        self.points, self.origin, self.skipped, self.format, self.total = points, origin, skipped, fmt, total
        self.notes: list[str] = []


def _err(path, msg: str) -> GridError:
    return GridError(f"{path}: {msg}")


def _finite(path, xyz: np.ndarray, origin, fmt: str) -> Cloud:
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    ok = np.all(np.isfinite(xyz), axis=1)
    pts = xyz[ok]
    if len(pts) and np.abs(pts).max() > 1e9:
        raise _err(path, f"a point lies {np.abs(pts).max():.3g} units from the origin (beyond 1e9)")
    return Cloud(pts, np.asarray(origin, dtype=float), int(len(xyz) - ok.sum()), fmt, len(xyz))


@dataclass
class _PcdLayout:
    """A PCD header, validated: per field its name, SIZE, TYPE, COUNT; the point count, viewpoint and DATA."""

    fields: list[str]
    sizes: list[int]
    types: list[str]
    counts: list[int]
    npts: int
    viewpoint: list[float]
    mode: str  # "ascii", "binary" or "binary_compressed"

    @property
    def row(self) -> int:
        """Bytes per point."""
        return sum(s * c for s, c in zip(self.sizes, self.counts, strict=True))

    @property
    def xyz(self) -> list[int]:
        """The indices of the x, y and z fields."""
        return [self.fields.index(f) for f in ("x", "y", "z")]

    def dtype(self) -> np.dtype:
        """One binary record: field i is ``f{i}``, its type and COUNT."""
        return np.dtype([(f"f{i}", _PCD_TYPES[(t, s)], (c,))
                         for i, (t, s, c) in enumerate(zip(self.types, self.sizes, self.counts, strict=True))])


def read_pcd(path: Path, limit: int | None = None) -> Cloud:
    """A PCD v0.5-0.7 file (DATA ascii, binary or binary_compressed)."""
    limit = grid_memory_limit() if limit is None else limit
    data = Path(path).read_bytes()
    check_memory(len(data), f"{path}: reading the file", limit)
    header, pos = _pcd_header(path, data)
    lay = _pcd_layout(path, header)
    check_memory(lay.npts * (lay.row + 48), f"{path}: {lay.npts} points", limit)
    body = data[pos:]
    extra = ""
    if lay.mode == "ascii":
        xyz = _pcd_ascii(path, body, lay)
    elif lay.mode == "binary":
        xyz = _pcd_binary(path, body, lay)
    else:
        xyz, extra = _pcd_compressed(path, body, lay)
    cloud = _finite(path, xyz, lay.viewpoint[:3], f"pcd ({lay.mode})")
    cloud.notes = [extra] if extra else []
    return cloud


def _pcd_header(path: Path, data: bytes) -> tuple[dict[str, list[str]], int]:
    """The header lines up to DATA: keyword -> its values, and the offset of the body."""
    header: dict[str, list[str]] = {}
    for line, pos in header_lines(data, _err(path, "bad PCD header: no DATA line"),
                                  lambda raw: _err(path, f"bad PCD header: non-ASCII bytes in line {raw[:40]!r}")):
        key, *vals = line.split()
        if key not in _PCD_KEYS:
            raise _err(path, f"bad PCD header: unknown keyword {key[:30]!r}")
        if key in header:
            raise _err(path, f"bad PCD header: {key} given twice")
        header[key] = vals
        if key == "DATA":
            return header, pos
    raise AssertionError("header_lines ends only by raising")  # unreachable: it raises at the end of the data


def _pcd_layout(path: Path, header: dict[str, list[str]]) -> _PcdLayout:
    """Check the header's keywords against each other (counts, types, the x y z fields, VIEWPOINT, DATA)."""
    for key in ("FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT", "POINTS"):
        if key not in header:
            raise _err(path, f"bad PCD header: {key} missing")
    fields = header["FIELDS"]
    nf = len(fields)

    def ints(key: str) -> list[int]:
        try:
            out = [int(v) for v in header[key]]
        except ValueError:
            raise _err(path, f"bad PCD header: {key} {' '.join(header[key])[:40]!r}: not integers") from None
        if any(v < 0 for v in out):
            raise _err(path, f"bad PCD header: {key} is negative")
        return out

    sizes, counts = ints("SIZE"), (ints("COUNT") if "COUNT" in header else [1] * nf)
    types = header["TYPE"]
    if not (len(sizes) == len(types) == len(counts) == nf) or nf == 0:
        raise _err(path, f"bad PCD header: FIELDS, SIZE, TYPE and COUNT have {nf}, {len(sizes)}, {len(types)}, "
                         f"{len(counts)} entries")
    (width,), (height,), (npts,) = ints("WIDTH"), ints("HEIGHT"), ints("POINTS")
    if width * height != npts:
        raise _err(path, f"wrong counts: WIDTH {width} x HEIGHT {height} != POINTS {npts}")
    for f in ("x", "y", "z"):
        if f not in fields:
            raise _err(path, f"no {f} field (FIELDS {' '.join(fields)[:60]})")
    for f, s, t, c in zip(fields, sizes, types, counts, strict=True):
        if (t, s) not in _PCD_TYPES or c < 1:
            raise _err(path, f"bad PCD header: field {f[:20]!r}: TYPE {t[:5]} SIZE {s} COUNT {c} not supported")
    for f in ("x", "y", "z"):
        i = fields.index(f)
        if counts[i] != 1 or types[i] != "F":
            raise _err(path, f"field {f} must be a float with COUNT 1")
    vp = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    if "VIEWPOINT" in header:
        try:
            vp = [float(v) for v in header["VIEWPOINT"]]
        except ValueError:
            raise _err(path, "bad PCD header: VIEWPOINT must be 7 numbers") from None
        if len(vp) != 7 or not all(math.isfinite(v) for v in vp):
            raise _err(path, "bad PCD header: VIEWPOINT must be 7 finite numbers (tx ty tz qw qx qy qz)")
    mode = header["DATA"]
    if len(mode) != 1 or mode[0] not in ("ascii", "binary", "binary_compressed"):
        raise _err(path, f"bad PCD header: DATA {' '.join(mode)[:30]!r}: ascii, binary or binary_compressed")
    return _PcdLayout(fields, sizes, types, counts, npts, vp, mode[0])


def _pcd_ascii(path: Path, body: bytes, lay: _PcdLayout) -> np.ndarray:
    """DATA ascii: whitespace-separated values, COUNT per field, point after point -> (N, 3) x y z."""
    tokens = body.split()
    npts, per = lay.npts, sum(lay.counts)
    if len(tokens) != npts * per:
        raise _err(path, f"wrong counts: {len(tokens)} values, POINTS {npts} x {per} per point expected")
    offs = np.cumsum([0] + lay.counts)
    try:
        vals = np.array([float(t) for t in tokens], dtype=np.float64).reshape(npts, per) if npts else \
            np.zeros((0, per))
    except ValueError:
        raise _err(path, "ascii data: a value is not a number") from None
    return vals[:, [offs[i] for i in lay.xyz]]


def _pcd_binary(path: Path, body: bytes, lay: _PcdLayout) -> np.ndarray:
    """DATA binary: packed records, one per point -> (N, 3) x y z."""
    npts, row = lay.npts, lay.row
    if len(body) != npts * row:
        raise _err(path, f"truncated or wrong counts: {len(body)} data bytes, POINTS {npts} x {row} "
                         f"bytes expected")
    rec = np.frombuffer(body, dtype=lay.dtype())
    return np.stack([rec[f"f{i}"][:, 0].astype(np.float64) for i in lay.xyz], axis=1)


def _pcd_compressed(path: Path, body: bytes, lay: _PcdLayout) -> tuple[np.ndarray, str]:
    """DATA binary_compressed: two uint32 sizes, then one LZF block holding the fields column after column
    -> (N, 3) x y z and a note (bytes after the block, ignored) or ""."""
    npts, row = lay.npts, lay.row
    extra = ""
    if len(body) < 8:
        raise _err(path, "truncated: the compressed block's sizes are missing")
    csize, usize = (int(v) for v in np.frombuffer(body[:8], dtype="<u4"))
    if usize != npts * row:
        raise _err(path, f"wrong counts: the compressed block holds {usize} bytes, POINTS {npts} x {row} "
                         f"bytes expected")
    if csize > len(body) - 8:
        raise _err(path, f"truncated: the compressed block has {len(body) - 8} bytes, the header says {csize}")
    if csize < len(body) - 8:  # PCL writes past the block (its reader ignores the rest), so do we
        extra = f"{len(body) - 8 - csize} bytes after the compressed block ignored (as PCL does)"
    body = body[:8 + csize]
    try:
        import lzf
    except ImportError:
        raise _err(path, "binary_compressed PCD needs the lzf module: pip install 'voxcegar[pointcloud]'") from None
    if usize == 0:
        raw = b""
    else:
        try:
            raw = lzf.decompress(body[8:], usize)
        except Exception as exc:
            raise _err(path, f"the compressed block does not decompress: {exc}") from None
        if raw is None or len(raw) != usize:
            raise _err(path, f"the compressed block does not decompress to its stated {usize} bytes")
    # column-major: each field's values for all points, one after the other
    ix = lay.xyz
    by: dict[int, np.ndarray] = {}
    off = 0
    for i, (s, c) in enumerate(zip(lay.sizes, lay.counts, strict=True)):
        n_b = npts * s * c
        if i in ix:
            by[i] = np.frombuffer(raw[off:off + n_b], dtype=_PCD_TYPES[(lay.types[i], s)])
        off += n_b
    xyz = np.stack([by[i].astype(np.float64) for i in ix], axis=1) if npts else np.zeros((0, 3))
    return xyz, extra


def read_ply(path: Path, limit: int | None = None) -> Cloud:
    try:
        import plyfile
    except ImportError:
        raise _err(path, "reading PLY needs plyfile: pip install 'voxcegar[pointcloud]'") from None
    size = Path(path).stat().st_size
    check_memory(4 * size, f"{path}: reading the file", limit)
    head = Path(path).read_bytes()[:4096]
    m = re.search(rb"element vertex (\d+)", head)
    if m and int(m.group(1)) * 12 > 64 * max(size, 1):
        raise _err(path, f"wrong counts: element vertex {int(m.group(1))} in a {size}-byte file")
    try:
        ply = plyfile.PlyData.read(str(path))
        v = ply["vertex"]
        xyz = np.stack([np.asarray(v[a], dtype=np.float64) for a in ("x", "y", "z")], axis=1)
    except Exception as exc:  # plyfile raises PlyParseError, ValueError, KeyError, struct errors, ...
        msg = " ".join(str(exc).split())[:120] or type(exc).__name__
        raise _err(path, f"cannot read as PLY: {msg}") from None
    return _finite(path, xyz, (0.0, 0.0, 0.0), "ply")


def read_xyz(path: Path, limit: int | None = None) -> Cloud:
    """Plain text, one point per line: x y z [more columns ignored]; '#' comments and blank lines skipped."""
    size = Path(path).stat().st_size
    check_memory(40 * size, f"{path}: reading the file", limit)
    try:
        text = Path(path).read_bytes().decode("ascii")
    except UnicodeDecodeError as exc:
        raise _err(path, f"not an XYZ text file: non-ASCII byte at {exc.start}") from None
    if text and not text.endswith("\n"):
        raise _err(path, "truncated: the last line does not end with a newline (an XYZ file holds no count, "
                         "so a file cut between lines cannot be told from a complete one)")
    rows, ncol = [], None
    for lineno, line in enumerate(text.splitlines(), 1):
        s = line.split("#", 1)[0].replace(",", " ").split()
        if not s:
            continue
        if ncol is None:
            ncol = len(s)
            if ncol < 3:
                raise _err(path, f"line {lineno}: {len(s)} values, at least x y z expected")
        if len(s) != ncol:
            raise _err(path, f"wrong counts: line {lineno} has {len(s)} values, the first point {ncol}")
        try:
            rows.append([float(v) for v in s[:3]])
        except ValueError:
            raise _err(path, f"line {lineno}: {line.strip()[:40]!r}: not numbers") from None
    if not rows:
        raise _err(path, "no points")
    return _finite(path, np.array(rows), (0.0, 0.0, 0.0), "xyz")


def read_cloud(path: Path, limit: int | None = None) -> Cloud:
    suffix = Path(path).suffix.lower()
    reader = {".pcd": read_pcd, ".ply": read_ply}.get(suffix, read_xyz)
    return reader(Path(path), limit)


class PointCloudSource(Source):
    name = "pointcloud"
    description = "a point cloud (PCD, PLY, XYZ): voxels within margin of a point; unknown space free or SOLID"
    keys = ("bounds", "resolution", "margin", "unknown", "origin", "crop")
    part_keys = ("margin", "unknown", "origin", "crop")
    suffixes = (".pcd", ".xyz", ".txt", ".pts")
    path: Path

    def __init__(self, path, margin=None, unknown="free", origin=None, crop=False, bounds=None,
                 resolution=None) -> None:
        self.path, self.margin, self.unknown, self.origin, self.crop = path, margin, unknown, origin, crop
        self.bounds, self.resolution = bounds, resolution
        self._cloud: Cloud | None = None

    @classmethod
    def parse(cls, c, table, prefix, base_dir, part):
        from ..scenario import _env_path
        path = _env_path(c, table[cls.name], f"{prefix}.{cls.name}", base_dir)
        margin = c.length(table["margin"], f"{prefix}.margin", zero=True) if "margin" in table else None
        unknown = c.string(table.get("unknown", "free"), f"{prefix}.unknown")
        if unknown not in ("free", "solid"):
            raise c.fail(f"{prefix}.unknown", unknown, "must be \"free\" or \"solid\"")
        origin = c.coordinate(table["origin"], f"{prefix}.origin") if "origin" in table else None
        crop = table.get("crop", False)
        if not isinstance(crop, bool):
            raise c.fail(f"{prefix}.crop", crop, f"must be true or false, got {type(crop).__name__}")
        bounds = resolution = None
        if not part:
            resolution = c.pow2(c.required(table, prefix, "resolution"), f"{prefix}.resolution")
            if "bounds" in table:
                b = c.table(table["bounds"], f"{prefix}.bounds", ("min", "size"))
                bounds = (c.coordinate(c.required(b, f"{prefix}.bounds", "min"), f"{prefix}.bounds.min"),
                          c.length(c.required(b, f"{prefix}.bounds", "size"), f"{prefix}.bounds.size"))
        return cls(path, margin, unknown, origin, crop, bounds, resolution)

    def cloud(self) -> Cloud:
        if self._cloud is None:
            self._cloud = read_cloud(self.path)
            if len(self._cloud.points) == 0:
                raise _err(self.path, f"no finite point ({self._cloud.skipped} non-finite)")
        return self._cloud

    def load(self, source=None):
        from .compose import Part, compose
        return compose([Part(self, 1.0, Place(), "environment")], self.bounds, self.resolution,
                       source or str(self.path))

    def extent(self, units, place):
        w = place.apply(self.cloud().points * units)
        m = self.margin or 0.0
        return w.min(axis=0) - m, w.max(axis=0) + m

    def rasterize(self, frame: Frame, units: float, place: Place, out: np.ndarray, what: str) -> list[str]:
        cl = self.cloud()
        v = frame.voxel
        m = v if self.margin is None else self.margin
        w = place.apply(cl.points * units)
        t = np.asarray(frame.translate, dtype=float)
        inside = np.all((w - m >= t) & (w + m <= t + frame.size), axis=1)
        notes = [f"{what}: {self.path.name}: {cl.format}, {cl.total} points, {len(w)} finite"
                 + (f", {cl.skipped} NaN or infinite skipped" if cl.skipped else "")
                 + f"; margin {m:.4g} m"] + [f"{what}: {n}" for n in cl.notes]
        if not inside.all():
            k = int((~inside).sum())
            if not self.crop:
                raise GridError(f"{what}: {k} points (with their margin) lie outside environment.bounds "
                                f"{_fmt(t)} .. {_fmt(t + frame.size)} m; enlarge the bounds, or set crop = true "
                                f"to drop them (space outside the grid counts as free)")
            notes.append(f"warning: {what}: crop = true: {k} points outside environment.bounds dropped")
            w = w[inside]
        check_memory(out.size * 2 + w.nbytes * 8, f"{what}: {len(w)} points at {frame.resolution}^3")
        mag = float(np.abs(w).max()) + m if len(w) else 0.0
        eps = slack(frame, mag)
        if self.unknown == "free":
            mark_aabbs(out, frame, w - m, w + m, eps)
            return notes
        origin = np.asarray(self.origin if self.origin is not None else cl.origin, dtype=float)
        o = place.apply((origin * units).reshape(1, 3))[0]
        seen = _seen_free(frame, o, w)
        hits = np.zeros_like(out)
        mark_aabbs(hits, frame, w - m, w + m, eps)
        out |= ~seen | hits
        notes.append(f"{what}: unknown = \"solid\": rays from {_fmt(o)} m; {int(seen.sum())} voxels seen free, "
                     f"the other {out.size - int(seen.sum())} of the grid SOLID unless seen")
        return notes

    @classmethod
    def sniff(cls, path, head):
        if head.startswith(b"ply"):
            m = re.search(rb"element face (\d+)", head)
            return not (m and int(m.group(1)) > 0)
        if head.lstrip().startswith((b"# .PCD", b"VERSION", b"FIELDS")):
            return True
        return path.suffix.lower() in cls.suffixes

    @classmethod
    def info(cls, path: Path) -> dict[str, Any]:
        cl = read_cloud(path)
        facts: dict[str, Any] = {"format": cl.format, "points": cl.total, "finite": len(cl.points),
                                 "skipped_nonfinite": cl.skipped, "origin": cl.origin.tolist()}
        if cl.notes:
            facts["note_file"] = "; ".join(cl.notes)
        if len(cl.points):
            facts["solid_extent"] = [cl.points.min(axis=0).tolist(), cl.points.max(axis=0).tolist()]
            facts["note"] = ("the points' extent in the file's unit (metres unless the scenario sets units); "
                             "the SOLID voxels reach one margin beyond it")
        return facts


def _seen_free(frame: Frame, o: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(n, n, n) bool: voxels some ray o -> p passes through (interior sample) strictly before p."""
    n, v = frame.resolution, frame.voxel
    t0 = np.asarray(frame.translate, dtype=float)
    seen = np.zeros((n, n, n), dtype=bool)
    d = pts - o
    length = np.linalg.norm(d, axis=1)
    steps = np.maximum(1, np.ceil(length / (v / 2))).astype(np.int64)  # samples at k / steps, k < steps
    budget = 1 << 22
    i = 0
    order = np.arange(len(pts))
    while i < len(pts):
        cum = np.cumsum(steps[i:])
        j = i + max(1, int(np.searchsorted(cum, budget)))
        rows = order[i:j]
        cnt = steps[rows]
        r = np.repeat(rows, cnt)
        k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        s = o + d[r] * (k / steps[r])[:, None]
        u = (s - t0) / v
        fl = np.floor(u)
        fr = u - fl
        good = np.all((fr > 1e-6) & (fr < 1 - 1e-6) & (fl >= 0) & (fl < n), axis=1)
        idx = fl[good].astype(np.int64)
        seen[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        i = j
    return seen


def _fmt(v) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in np.asarray(v).tolist()) + "]"
