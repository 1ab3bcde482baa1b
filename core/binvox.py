"""Strict reader and writer for binvox voxel files (versions 1 and 2).

Format (patrickmin.com/binvox/binvox.html): an ASCII header

    #binvox 1            (or 2)
    dim n n n
    translate x y z      (metres, the cube's minimum corner)
    scale s              (metres, the cube's side)
    data

then (value, count) byte pairs, count 1..255, run-length encoding the voxels in
stored order: x outermost, then z, then y fastest. Version 1 values are 0/1;
version 2 values 1..255 are all SOLID.

The reader accepts blank lines, ``#`` comments (also after values), extra
whitespace/tabs and header keys in any order, and rejects everything else with a
one-line ``GridError`` naming the file and the offending key or value.
"""

from __future__ import annotations

import math
import os
import re
from typing import BinaryIO

import numpy as np

from voxcegar.core.grid import GridError, VoxelGrid, check_frame, is_pow2, next_pow2, pad_to_pow2, size_text

__all__ = ["read_binvox", "write_binvox"]

_MAX_HEADER_BYTES = 64 * 1024  # real headers are < 200 bytes; stop early on a binary file
_MAX_LINE_BYTES = 4096
# Decode in chunks of pairs into one preallocated grid: each np.repeat temporary
# is then <= 255 * chunk bytes (plus 8 B/pair for its intp cast of the counts),
# instead of a second dense-sized array.
_CHUNK_PAIRS = 1 << 16
_MAX_RUN = 255
# the format's numbers as binvox writes them: plain decimal integers, decimals with an optional
# exponent; no underscores, inf, nan, hex or other Python-only syntax
_INT = re.compile(rb"[+-]?[0-9]+")
_DECIMAL = re.compile(rb"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")


def _err(path: str | os.PathLike[str], msg: str) -> GridError:
    return GridError(f"{os.fspath(path)}: {msg}")


def _show(tok: bytes) -> str:
    """A header token as text for an error message, never raising on odd bytes."""
    return repr(tok.decode("latin-1"))


def _parse_header(f: BinaryIO, path: str | os.PathLike[str]) -> tuple[int, tuple[int, int, int], np.ndarray, float]:
    """Parse the header up to and including the ``data`` line.

    Returns (version, dims, translate (3,) metres, scale metres); ``f`` is left at
    the first data byte.
    """
    first = f.readline(_MAX_LINE_BYTES)
    toks = first.split()
    if not toks or toks[0] != b"#binvox":
        raise _err(path, f"bad magic {_show(first[:16].rstrip())}, expected '#binvox 1' or '#binvox 2'")
    if len(toks) < 2 or (len(toks) > 2 and not toks[2].startswith(b"#")):
        raise _err(path, f"bad magic line {_show(first.rstrip())}, expected '#binvox <version>'")
    if not _INT.fullmatch(toks[1]):
        raise _err(path, f"non-numeric version {_show(toks[1])}")
    version = int(toks[1])
    if version not in (1, 2):
        raise _err(path, f"unknown version {version} (supported: 1, 2)")

    fields: dict[bytes, list[bytes]] = {}
    seen = len(first)
    while True:
        line = f.readline(_MAX_LINE_BYTES)
        if not line:
            raise _err(path, "header ends without a 'data' line")
        seen += len(line)
        if seen > _MAX_HEADER_BYTES or (len(line) == _MAX_LINE_BYTES and not line.endswith(b"\n")):
            raise _err(path, f"header longer than {_MAX_HEADER_BYTES} bytes or a line over "
                             f"{_MAX_LINE_BYTES} bytes without a 'data' line")
        words = line.split(b"#", 1)[0].split()  # drop comments, then any whitespace
        if not words:
            continue
        key, vals = words[0], words[1:]
        if key == b"data":
            if vals:
                raise _err(path, f"unexpected values after 'data': {_show(b' '.join(vals))}")
            break
        if key not in (b"dim", b"translate", b"scale"):
            raise _err(path, f"unknown header key {_show(key)}")
        if key in fields:
            raise _err(path, f"duplicate header key {_show(key)}")
        want = 1 if key == b"scale" else 3
        if len(vals) != want:
            raise _err(path, f"'{key.decode()}' needs {want} value(s), got {len(vals)}: "
                             f"{_show(b' '.join(vals))}")
        fields[key] = vals

    for key in (b"dim", b"translate", b"scale"):
        if key not in fields:
            raise _err(path, f"missing '{key.decode()}' in header")

    dims: list[int] = []
    for tok in fields[b"dim"]:
        if not _INT.fullmatch(tok):
            raise _err(path, f"non-numeric 'dim' value {_show(tok)} (want a positive integer)")
        d = int(tok)
        if d <= 0:
            raise _err(path, f"non-positive 'dim' value {d}")
        dims.append(d)

    def floats(key: bytes) -> list[float]:
        out = []
        for tok in fields[key]:
            if not _DECIMAL.fullmatch(tok):
                raise _err(path, f"non-numeric '{key.decode()}' value {_show(tok)} (want a decimal number)")
            out.append(float(tok))
        return out

    translate = floats(b"translate")
    if not all(math.isfinite(t) for t in translate):
        raise _err(path, f"'translate' {b' '.join(fields[b'translate']).decode()}: overflows to infinity")
    (scale,) = floats(b"scale")
    if not (math.isfinite(scale) and scale > 0):
        raise _err(path, f"'scale' must be positive and finite, got {fields[b'scale'][0].decode()}")
    return version, (dims[0], dims[1], dims[2]), np.array(translate, dtype=float), scale


def read_binvox(path: str | os.PathLike, *, memory_limit: int = 4 * 2**30) -> tuple[VoxelGrid, str]:
    """Read a binvox file into a cubic 2^k grid.

    path         : binvox file, version 1 or 2
    memory_limit : bytes; a dense grid larger than this is refused before any
                   allocation (the grid is 1 byte per voxel, after padding)

    Returns (grid, note). ``grid.occupancy`` is (side, side, side) bool indexed
    [x, y, z], a non-contiguous transposed view of the decoded stored order
    when no padding was needed (no copy, so peak memory stays near 1x dense).
    A dim that is not a power of two is padded with free voxels at the high end
    to the next power of two, keeping translate and the voxel size (so the
    scale grows to ``scale * side / dim``); ``note`` then says so, else "".
    """
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise _err(path, f"cannot open: {exc.strerror or exc}") from None
    with f:
        version, dims, translate, scale = _parse_header(f, path)
        if len(set(dims)) != 1:
            raise _err(path, f"non-cubic dims {dims[0]} {dims[1]} {dims[2]} are not supported")
        n = dims[0]
        side = next_pow2(n)
        nvox = n ** 3
        if side ** 3 > memory_limit:
            raise _err(path, f"'dim' {n} {n} {n}: the dense {side}^3 grid would allocate {size_text(side ** 3)} "
                             f"({side ** 3} bytes), over the grid memory limit of {size_text(memory_limit)} "
                             f"({memory_limit} bytes, VOXCEGAR_GRID_MEMORY_GB)")
        # the frame as padded (translate and the voxel size kept): refused before the data is read
        check_frame(translate, scale * side / n, side, os.fspath(path),
                    "'translate'", f"'scale' {scale!r}")
        # Every pair covers >= 1 voxel, so more than 2*nvox bytes must overflow:
        # refuse before reading a huge data section into memory.
        nbytes = os.fstat(f.fileno()).st_size - f.tell()
        if nbytes % 2:
            raise _err(path, f"odd data byte count {nbytes} (data must be (value, count) byte pairs)")
        if nbytes > 2 * nvox:
            raise _err(path, f"data has {nbytes // 2} runs, more than the {nvox} voxels of "
                             f"dim {n} {n} {n} (runs overflow the dims)")
        raw = np.frombuffer(f.read(nbytes), dtype=np.uint8)
    if raw.size != nbytes:  # the file shrank under us
        raise _err(path, f"read {raw.size} data bytes, expected {nbytes}")

    values, counts = raw[0::2], raw[1::2]
    if counts.size and counts.min() == 0:
        i = int(np.argmin(counts))
        raise _err(path, f"zero run count in run {i} (data byte {2 * i + 1})")
    if version == 1 and values.size and values.max() > 1:
        i = int(np.argmax(values > 1))
        raise _err(path, f"version 1 value {int(values[i])} in run {i} (data byte {2 * i}); "
                         f"must be 0 or 1")
    total = int(counts.sum(dtype=np.int64))  # buffered reduction: no int64 copy of counts
    if total < nvox:
        raise _err(path, f"truncated data: runs cover {total} of {nvox} voxels of dim {n} {n} {n}")
    if total > nvox:
        raise _err(path, f"runs overflow the dims: they cover {total} voxels, "
                         f"dim {n} {n} {n} has {nvox}")

    solid = values != 0  # v2: any value 1..255 is SOLID
    flat = np.empty(nvox, dtype=bool)
    pos = 0
    for lo in range(0, counts.size, _CHUNK_PAIRS):
        c = counts[lo:lo + _CHUNK_PAIRS]
        k = int(c.sum(dtype=np.int64))
        flat[pos:pos + k] = np.repeat(solid[lo:lo + _CHUNK_PAIRS], c)
        pos += k
    del raw, values, counts, solid

    occ = flat.reshape(n, n, n).transpose(0, 2, 1)  # stored [x, z, y] -> view [x, y, z]
    note = ""
    if not is_pow2(n):
        occ = pad_to_pow2(occ, f"{os.fspath(path)}: 'dim' {n} {n} {n}", memory_limit)
        scale = scale * side / n
        note = f"padded {n}^3 to {side}^3 with free voxels"
    try:
        grid = VoxelGrid(occ, translate, float(scale))
    except GridError as exc:
        raise _err(path, str(exc)) from None
    return grid, note


def _runs(flat: np.ndarray) -> np.ndarray:
    """(N,) bool in stored order -> (2P,) uint8 interleaved (value, count), counts 1..255."""
    n = flat.size
    if n == 0:
        return np.zeros(0, dtype=np.uint8)
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    starts = np.concatenate(([0], change))
    lengths = np.diff(np.concatenate((starts, [n])))
    vals = flat[starts]
    # Split each run into ceil(L/255) pieces: all 255 but the last, which takes the rest.
    pieces = (lengths + _MAX_RUN - 1) // _MAX_RUN
    last = np.cumsum(pieces) - 1
    counts = np.full(int(last[-1]) + 1, _MAX_RUN, dtype=np.int64)
    counts[last] = lengths - _MAX_RUN * (pieces - 1)
    out = np.empty(2 * counts.size, dtype=np.uint8)
    out[0::2] = np.repeat(vals, pieces)
    out[1::2] = counts
    return out


def write_binvox(grid: VoxelGrid, path: str | os.PathLike) -> None:
    """Write ``grid`` as a version 1 binvox file with the standard header.

    grid : (n, n, n) occupancy [x, y, z], translate (3,) metres, scale metres.
    Floats are written with ``repr`` so they read back bit-exactly.
    """
    occ = np.asarray(grid.occupancy, dtype=bool)
    n = occ.shape[0]
    flat = np.ascontiguousarray(occ.transpose(0, 2, 1)).reshape(-1)  # [x, y, z] -> stored [x, z, y]
    t = [float(v) for v in grid.translate]
    header = (f"#binvox 1\ndim {n} {n} {n}\n"
              f"translate {t[0]!r} {t[1]!r} {t[2]!r}\nscale {float(grid.scale)!r}\ndata\n")
    data = _runs(flat)
    try:
        with open(path, "wb") as f:
            f.write(header.encode("ascii"))
            f.write(data.tobytes())
    except OSError as exc:
        raise _err(path, f"cannot write: {exc.strerror or exc}") from None
