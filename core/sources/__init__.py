"""Environment sources: where SOLID voxels come from (grid files, boxes, meshes, point clouds, OctoMaps).

A source is a class registered through the ``register_sources`` hook (``core/hookspecs.py``), built-ins and
third parties alike (entry-point group ``voxcegar``). The class owns

- its TOML keys: ``name`` is the key that names the source (``binvox = "cell.binvox"``), ``keys`` the other
  keys of the single-source form (``[environment]``), ``part_keys`` those of an ``[[environment.part]]``
  (the host adds ``units`` and ``place`` to every part);
- their validation: :meth:`Source.parse` with the scenario's ``_Checker`` (one-line ``ScenarioError``);
- its loaders: :meth:`Source.load` (the single form: the source's own grid, as before) and
  :meth:`Source.rasterize` (a part: a conservative occupancy in the requested frame, placed);
- its ``info`` and its sniffing (:meth:`Source.sniff`, :meth:`Source.info`) for ``voxcegar info``.

Conservative means: every point of the source's obstacle lies in a SOLID voxel of what a loader returns.
Units: metres in the world; ``units`` converts the source's own length unit; ``place`` is the source frame's
pose in the world: ``world = R (units * x) + translate``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar
from collections.abc import Callable, Iterator, Sequence

import numpy as np

from ..grid import GridError, VoxelGrid

__all__ = ["Source", "Frame", "Place", "UNITS", "sources", "get_source", "sniff", "parse_place", "as_point",
           "header_lines"]

# metres per source unit (as core/mesh.py converts a mesh's)
UNITS: dict[str, float] = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "inch": 0.0254}


def as_point(v: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """Three coordinates -> (x, y, z) floats; a ValueError if there are not exactly three."""
    x, y, z = (float(a) for a in v)
    return x, y, z


@dataclass(frozen=True)
class Frame:
    """The common Max grid: the cube [translate, translate + size] split into resolution^3 voxels (metres)."""

    translate: tuple[float, float, float]
    size: float
    resolution: int

    @property
    def voxel(self) -> float:
        return self.size / self.resolution


@dataclass(frozen=True)
class Place:
    """A rigid placement: ``world = rotation @ x + translate`` (metres).

    perm : when the rotation is exactly a signed axis permutation (identity, multiples of 90 degrees),
           ``perm[a] = (source axis, sign)`` for each world axis ``a``; else None (a general rotation).
    """

    translate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    perm: tuple | None = ((0, 1), (1, 1), (2, 1))

    @property
    def matrix(self) -> np.ndarray:
        return np.asarray(self.rotation, dtype=float)

    @property
    def identity(self) -> bool:
        return self.perm == ((0, 1), (1, 1), (2, 1)) and self.translate == (0.0, 0.0, 0.0)

    def apply(self, pts: np.ndarray) -> np.ndarray:
        """(N, 3) source metres -> (N, 3) world metres."""
        pts = np.asarray(pts, dtype=float).reshape(-1, 3)
        return pts @ self.matrix.T + np.asarray(self.translate, dtype=float)


def _perm_of(m: Sequence[Sequence[float]]) -> tuple | None:
    """The signed permutation an exactly {-1, 0, 1} rotation matrix is, else None."""
    out = []
    for a in range(3):
        row = [float(v) for v in m[a]]
        nz = [(i, v) for i, v in enumerate(row) if v != 0.0]
        if len(nz) != 1 or abs(nz[0][1]) != 1.0:
            return None
        out.append((nz[0][0], int(nz[0][1])))
    return tuple(out) if sorted(i for i, _ in out) == [0, 1, 2] else None


def _rpy_matrix(rpy: Sequence[float], degrees: bool) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (fixed axes x, y, z; the URDF / ROS convention).

    In degrees, a multiple of 90 has its exact cosine and sine (0, +-1), so such a rotation is an exact
    signed permutation and grids placed with it stay on their lattice.
    """
    def cs(a: float) -> tuple[float, float]:
        if degrees and float(a) % 90.0 == 0.0:
            q = int(round(float(a) / 90.0)) % 4
            return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[q]
        r = math.radians(a) if degrees else float(a)
        return math.cos(r), math.sin(r)

    (cr, sr), (cp, sp), (cy, sy) = cs(rpy[0]), cs(rpy[1]), cs(rpy[2])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]], dtype=float)
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]], dtype=float)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]], dtype=float)
    return rz @ ry @ rx


def _quat_matrix(q: Sequence[float]) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]], dtype=float)


def parse_place(c: Any, value: Any, key: str) -> Place:
    """``place = {translate = [x, y, z], rotate = [r, p, y], degrees = true}`` or ``{translate, quaternion =
    [x, y, z, w]}`` (unit length within 1e-6; normalised) -> Place. Every problem is a one-line ScenarioError."""
    t = c.table(value, key, ("translate", "rotate", "degrees", "quaternion"))
    translate = c.coordinate(t["translate"], f"{key}.translate") if "translate" in t else (0.0, 0.0, 0.0)
    if "rotate" in t and "quaternion" in t:
        raise c.fail(key, t, "give rotate (roll, pitch, yaw) or quaternion, not both")
    degrees = t.get("degrees", False)
    if not isinstance(degrees, bool):
        raise c.fail(f"{key}.degrees", degrees, f"must be true or false, got {type(degrees).__name__}")
    if "degrees" in t and "rotate" not in t:
        raise c.fail(f"{key}.degrees", degrees, "only applies to rotate")
    if "rotate" in t:
        rpy = c.point(t["rotate"], f"{key}.rotate")
        m = _rpy_matrix(rpy, degrees)
    elif "quaternion" in t:
        q = c.list_(t["quaternion"], f"{key}.quaternion")
        if len(q) != 4:
            raise c.fail(f"{key}.quaternion", q, "a quaternion needs 4 components [x, y, z, w]")
        qv = [c.number(v, f"{key}.quaternion[{i}]") for i, v in enumerate(q)]
        norm = math.sqrt(sum(v * v for v in qv))
        if abs(norm - 1.0) > 1e-6:
            raise c.fail(f"{key}.quaternion", q, f"must have unit length (it has {norm:.9g})")
        m = _quat_matrix([v / norm for v in qv] if norm != 1.0 else qv)
    else:
        m = np.eye(3)
    rot = tuple(tuple(float(v) for v in row) for row in m)
    return Place(translate=as_point(translate), rotation=rot, perm=_perm_of(rot))


class Source:
    """One kind of environment source. Subclass, set the class attributes, override what applies.

    An instance is one parsed occurrence (one ``[environment]`` or one part), made by :meth:`parse`.
    """

    name: ClassVar[str] = ""              # the TOML key naming the source, and the plugin name
    description: ClassVar[str] = ""
    keys: ClassVar[tuple[str, ...]] = ()       # other keys of the single form ([environment])
    part_keys: ClassVar[tuple[str, ...] | None] = None  # other keys of a part (None: as `keys`)
    suffixes: ClassVar[tuple[str, ...]] = ()   # file suffixes for `voxcegar info` (lower case)
    #: in a part, the source defines its own voxel lattice (a grid); the composed resolution defaults from it
    is_grid: ClassVar[bool] = False

    path: Path | None = None

    @classmethod
    def parse(cls, c: Any, table: dict, prefix: str, base_dir: Path, part: bool) -> Source:
        """Validate ``table`` (its keys already checked against ``keys`` / ``part_keys``); ``prefix`` is the
        dotted key of the table (``environment`` or ``environment.part[1]``)."""
        raise NotImplementedError

    def environment_fields(self) -> dict[str, Any]:
        """Fields of the scenario's ``Environment`` this single-form source fills (kept for old callers)."""
        return {"path": self.path}

    def load(self, source: str | None = None) -> tuple[VoxelGrid, list[str]]:  # noqa: ARG002  (the interface: overrides use it)
        """The single form: the source's own grid and notes (``source``: the scenario file, for messages)."""
        raise GridError(f"environment source {self.name!r}: the single form needs environment.bounds and "
                        f"environment.resolution; write it as an [[environment.part]]")

    def extent(self, units: float, place: Place) -> tuple[np.ndarray, np.ndarray] | None:
        """World (lo, hi) metres that bound everything this part may make SOLID, placed; None: nothing."""
        raise NotImplementedError

    def native_voxel(self, units: float) -> float | None:  # noqa: ARG002  (the interface: grid sources use it)
        """A grid source's voxel edge in metres (sets the composed resolution by default); else None."""
        return None

    def rasterize(self, frame: Frame, units: float, place: Place, out: np.ndarray,
                  what: str) -> list[str]:
        """Set (OR into ``out``, (n, n, n) bool) every voxel of ``frame`` the placed source may occupy;
        return notes. ``what`` names the part for messages (``FILE: environment.part[1]``)."""
        raise NotImplementedError

    @classmethod
    def sniff(cls, path: Path, head: bytes) -> bool:  # noqa: ARG003  (the interface: content sniffers use head)
        """Is this file (``head``: its first 512 bytes) one this source reads? Default: by suffix."""
        return path.suffix.lower() in cls.suffixes

    @classmethod
    def info(cls, path: Path) -> dict[str, Any]:
        """Facts for ``voxcegar info``: at least ``format`` and, where known, ``solid_extent`` (metres)."""
        raise GridError(f"{path}: the {cls.name} source has no info")


def sources() -> dict[str, type[Source]]:
    """name -> Source class, every registered source (built-in and plugins)."""
    from .. import plugins
    return plugins.sources()


def get_source(name: str) -> type[Source]:
    from .. import plugins
    return plugins.get_source(name)


def sniff(path: Path) -> type[Source] | None:
    """The source class that claims ``path`` by its own sniffing (content first, then suffix)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
    except OSError as exc:
        raise GridError(f"{path}: cannot read: {exc.strerror or exc}") from None
    for cls in sources().values():
        if cls.sniff(path, head):
            return cls
    return None


def header_lines(data: bytes, no_end: GridError,
                 non_ascii: Callable[[bytes], GridError]) -> Iterator[tuple[str, int]]:
    """The lines of a file's ASCII header, stripped, blank and ``#`` comment lines skipped, each with the
    offset just after it. ``no_end``: raised when a line has no newline; ``non_ascii(raw line)``: the error
    for a line that is not ASCII. The caller stops at its header's last line."""
    pos = 0
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise no_end
        try:
            line = data[pos:end].decode("ascii").strip()
        except UnicodeDecodeError:
            raise non_ascii(data[pos:end]) from None
        pos = end + 1
        if line and not line.startswith("#"):
            yield line, pos


def solid_extent(occ: np.ndarray, translate: Sequence[float], voxel: float) -> list | None:
    """World [[lo], [hi]] metres of the SOLID voxels of a grid, None when none is SOLID."""
    if not occ.any():
        return None
    lo, hi = [], []
    for a in range(3):
        other = tuple(b for b in range(3) if b != a)
        idx = np.flatnonzero(occ.any(axis=other))
        lo.append(float(translate[a]) + int(idx[0]) * voxel)
        hi.append(float(translate[a]) + (int(idx[-1]) + 1) * voxel)
    return [lo, hi]
