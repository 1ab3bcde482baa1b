"""Scenario files: a TOML description of an environment, a gripper sphere and its motion.

The format is a fixed contract (see the project docs). Parsing is strict: every
problem is a :class:`ScenarioError` whose message is one line naming the file,
the dotted key and the offending value, so a user can fix the file without
reading a traceback. Segment indices in keys are 0-based, like ``waypoints[0]``.

Units: metres throughout; ``verify.timeout`` is in seconds.
"""

from __future__ import annotations

import math
import tomllib
from collections import deque
from dataclasses import dataclass, field
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import InputError
from .grid import is_pow2

if TYPE_CHECKING:
    from .sources import Source

# A successor must start where its predecessor ends, to this tolerance (metres).
CONTINUITY_TOL = 1e-6
# Lengths and coordinates beyond this (metres) are refused: a robot cell is not 1000 km wide, and
# larger values would overflow the voxel arithmetic instead of failing clearly.
MAX_LENGTH = 1e6

VERIFY_DEFAULTS: dict[str, Any] = {
    "base": 4, "max": None, "backend": "explicit", "refine": "single", "encoding": None, "timeout": None,
}

_TOP_KEYS = ("name", "environment", "robot", "motion", "behaviour", "targets", "verify")
_ENV_KINDS = ("binvox", "npy", "boxes", "mesh")
# Keys each environment kind accepts; anything else is an error, not ignored,
# because a stray `translate` next to a binvox would silently do nothing.
_ENV_KEYS = {
    "binvox": ("binvox",),
    "npy": ("npy", "translate", "voxel_size"),
    "boxes": ("boxes", "bounds", "resolution"),
    "mesh": ("mesh", "units", "resolution", "bounds", "fill"),
}
_ALL_ENV_KEYS = ("binvox", "npy", "translate", "voxel_size", "boxes", "bounds", "resolution",
                 "mesh", "units", "fill")
# mesh units (the mesh file's length unit; the scenario stays in metres), as core/mesh.py converts them
_MESH_UNITS = ("m", "mm", "cm", "inch")

_MISSING = object()  # "no value to show" in a ScenarioError (distinct from any TOML value)
_REPR_MAX = 60


def _short_repr(value: Any) -> str:
    r = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    return r if len(r) <= _REPR_MAX else r[:_REPR_MAX - 3] + "..."


def _one_line(s: str) -> str:
    # Names may hold newlines; the message must still be a single line.
    return s.replace("\r", "\\r").replace("\n", "\\n")


class ScenarioError(InputError):
    """A scenario file (or a command-line override) is invalid.

    file: how the source was named (the path as given, or "command line");
    key: dotted key such as ``motion.segment[2].waypoints[0]``, or None for whole-file problems;
    value: the offending value, if any; message: what is wrong.
    """

    def __init__(self, file: str, key: str | None, value: Any, message: str) -> None:
        self.file = str(file)
        self.key = key
        self.value = value
        self.message = message
        super().__init__(str(self))

    def __str__(self) -> str:
        parts = [self.file]
        if self.key is not None:
            parts.append(self.key if self.value is _MISSING else f"{self.key} = {_short_repr(self.value)}")
        parts.append(self.message)
        return _one_line(": ".join(parts))


@dataclass
class Segment:
    """A named polyline the gripper centre follows."""

    name: str
    waypoints: np.ndarray  # (k, 3) float, world metres, k >= 2


@dataclass
class Environment:
    """Where the obstacles come from: one source (``kind`` its name, ``source`` its parsed object, and the
    built-ins' fields below kept filled for older callers) or several placed parts (``kind = "composed"``)."""

    kind: str  # a source's name ("binvox", "npy", "boxes", "mesh", "pointcloud", "octomap", ...) or "composed"
    path: Path | None = None  # absolute, existing file (binvox, npy, mesh)
    translate: tuple | None = None  # npy: (3,) metres, minimum corner
    voxel_size: float | None = None  # npy: metres per voxel edge
    boxes: list[tuple[tuple, tuple]] = field(default_factory=list)  # boxes: (min, max) corners, metres
    bounds_min: tuple | None = None  # boxes, mesh (None: the mesh's bounding box): minimum corner of the cube covered
    bounds_size: float | None = None  # boxes, mesh: side of that cube, metres
    resolution: int | None = None  # boxes, mesh: voxels per side, a power of two
    box_names: list[str | None] = field(default_factory=list)  # boxes: parallel to `boxes`
    units: str | None = None  # mesh: the mesh file's length unit (m, mm, cm, inch)
    fill: bool | None = None  # mesh: also fill the interior of a watertight mesh
    #: the parsed source of the single form (a core.sources.Source); None for "composed"
    source: Any = None
    #: kind "composed": the [[environment.part]] list (core.sources.compose.Part); bounds_min / bounds_size /
    #: resolution then hold environment.bounds / resolution (None: the default)
    parts: list = field(default_factory=list)


@dataclass
class Scenario:
    """A validated scenario file. ``next`` has an entry for every segment ([] = the run ends)."""

    path: Path
    name: str
    environment: Environment
    radius: float
    step: float
    segments: list[Segment]
    start: str
    next: dict[str, list[str]]
    verify: dict
    warnings: list[str] = field(default_factory=list)
    #: the gripper as spheres: (offset from the pose, metres; radius, metres); ``radius`` is the largest
    spheres: list[tuple[tuple[float, float, float], float]] = field(default_factory=list)
    #: metres the robot must keep from every SOLID voxel (0: no contact)
    clearance: float = 0.0
    #: an arm (``robot.urdf``): a voxcegar.core.robot.body.ArmBody; segments are then joint values
    arm: Any = None
    #: ``[behaviour] tree``: the compiled tree (core.behaviour.compile.CompiledBehaviour), whose graph is the
    #: motion; ``segments`` and ``next`` are then empty and ``start`` is a target name
    behaviour: Any = None
    #: the tree's core.behaviour.spec.BehaviourSpec (what was compiled), or None
    behaviour_spec: Any = None



class _Checker:
    """Typed accessors that raise ScenarioError naming ``file`` and the dotted key."""

    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, key: str | None, value: Any, message: str) -> ScenarioError:
        return ScenarioError(self.file, key, value, message)

    def table(self, value: Any, key: str, allowed: tuple[str, ...]) -> dict:
        if not isinstance(value, dict):
            raise self.fail(key, value, f"must be a table, got {type(value).__name__}")
        for k, v in value.items():
            if k not in allowed:
                raise self.fail(_join(key, k), v, f"unknown key; allowed: {', '.join(allowed)}")
        return value

    def required(self, table: dict, parent: str, name: str) -> Any:
        if name not in table:
            raise self.fail(_join(parent, name), _MISSING, "missing (required)")
        return table[name]

    def number(self, value: Any, key: str) -> float:
        # bool is a subclass of int in Python, but `radius = true` is a mistake.
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, value, f"must be a number, got {type(value).__name__}")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(key, value, "must be finite")
        return x

    def positive(self, value: Any, key: str) -> float:
        x = self.number(value, key)
        if x <= 0:
            raise self.fail(key, value, "must be positive")
        return x

    def length(self, value: Any, key: str, zero: bool = False) -> float:
        """A length in metres: positive (or >= 0 with ``zero``) and at most MAX_LENGTH."""
        x = self.number(value, key)
        if x < 0 or (x == 0 and not zero):
            raise self.fail(key, value, "must be positive" if not zero else "must not be negative")
        if x > MAX_LENGTH:
            raise self.fail(key, value, f"must be at most {MAX_LENGTH:g} m")
        return x

    def coordinate(self, value: Any, key: str) -> tuple[float, float, float]:
        """A point in metres, each coordinate within +-MAX_LENGTH."""
        p = self.point(value, key)
        for i, x in enumerate(p):
            if abs(x) > MAX_LENGTH:
                raise self.fail(f"{key}[{i}]", x, f"must be within +-{MAX_LENGTH:g} m")
        return p

    def integer(self, value: Any, key: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, value, f"must be an integer, got {type(value).__name__}")
        return value

    def pow2(self, value: Any, key: str) -> int:
        n = self.integer(value, key)
        if n < 1:
            raise self.fail(key, value, "must be at least 1")
        if not is_pow2(n):
            raise self.fail(key, value, "must be a power of two")
        return n

    def string(self, value: Any, key: str, nonempty: bool = False) -> str:
        if not isinstance(value, str):
            raise self.fail(key, value, f"must be a string, got {type(value).__name__}")
        if nonempty and value == "":
            raise self.fail(key, value, "must be a non-empty string")
        return value

    def point(self, value: Any, key: str) -> tuple[float, float, float]:
        if not isinstance(value, list):
            raise self.fail(key, value, f"a point must be a list of 3 numbers, got {type(value).__name__}")
        if len(value) != 3:
            raise self.fail(key, value, "a point needs 3 coordinates")
        return tuple(self.number(c, f"{key}[{i}]") for i, c in enumerate(value))  # type: ignore[return-value]

    def list_(self, value: Any, key: str) -> list:
        if not isinstance(value, list):
            raise self.fail(key, value, f"must be a list, got {type(value).__name__}")
        return value


def _join(parent: str, name: str) -> str:
    # Bare TOML-style keys stay dotted; anything else (hostile names) is quoted so the key is unambiguous.
    if name.replace("_", "").replace("-", "").isalnum() and name.isascii():
        return f"{parent}.{name}" if parent else name
    return f"{parent}[{name!r}]" if parent else repr(name)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; raise ScenarioError on the first problem found."""
    p = Path(path)
    file = str(path)
    c = _Checker(file)
    try:
        with open(p, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise c.fail(None, _MISSING, f"cannot read: {exc.strerror or exc}") from None
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise c.fail(None, _MISSING, f"not UTF-8 text: {exc.reason} at byte {exc.start}") from None
    except tomllib.TOMLDecodeError as exc:
        raise c.fail(None, _MISSING, f"TOML syntax error: {exc}") from None

    c.table(doc, "", _TOP_KEYS)
    warnings: list[str] = []
    name = c.string(doc["name"], "name", nonempty=True) if "name" in doc else p.stem

    environment = _environment(c, c.required(doc, "", "environment"), p.parent)

    robot = c.required(doc, "", "robot")
    arm: Any = None
    attach: list[dict] = []
    if isinstance(robot, dict) and "urdf" in robot:  # an arm (issue 10): voxcegar.core.robot
        from .robot.spec import parse_arm
        arm, clearance, attach = parse_arm(c, robot, p.parent)
        spheres = [((0.0, 0.0, 0.0), float(arm.radii.max()))]
    else:
        spheres, clearance = _robot(c, robot)
    radius = max(r for _, r in spheres)

    motion = c.table(c.required(doc, "", "motion"), "motion", ("step", "segment"))
    step = c.length(c.required(motion, "motion", "step"), "motion.step")
    beh = doc.get("behaviour")
    if isinstance(beh, dict) and "tree" in beh:
        return _tree_scenario(c, doc, p, name=name, environment=environment, radius=radius, step=step,
                              spheres=spheres, clearance=clearance, arm=arm, attach=attach, motion=motion)
    if "targets" in doc:
        raise c.fail("targets", doc["targets"], "targets are for a behaviour tree ([behaviour] tree = ...)")
    segments = _segments(c, c.required(motion, "motion", "segment"), arm, p.parent)
    if arm is not None:
        from .robot.spec import attach_parts
        attach_parts(c, arm, attach, [s.name for s in segments])

    start, nxt = _behaviour(c, doc.get("behaviour", _MISSING), segments)
    _check_continuity(c, segments, nxt, explicit="behaviour" in doc and "next" in doc["behaviour"])
    warnings.extend(_unreachable(segments, start, nxt))

    verify = _verify(c, doc.get("verify", {}))
    return Scenario(path=p, name=name, environment=environment, radius=radius, step=step,
                    segments=segments, start=start, next=nxt, verify=verify, warnings=warnings,
                    spheres=spheres, clearance=clearance, arm=arm)


def _tree_scenario(c: _Checker, doc: dict, p: Path, *, name: str, environment: Environment, radius: float,
                   step: float, spheres: list, clearance: float, arm: Any, attach: list[dict], motion: dict
                   ) -> Scenario:
    """A scenario whose motion is a behaviour tree: the tree loaded, checked against the keys and compiled."""
    from .behaviour.compile import compile_behaviour
    from .behaviour.spec import parse_behaviour, unused

    if "segment" in motion:
        raise c.fail("motion.segment", _MISSING, "not used with [behaviour] tree (the tree's motions and [targets] "
                     "are the motion)")
    spec = parse_behaviour(c, doc["behaviour"], doc.get("targets"), p.parent, step, arm)
    compiled = compile_behaviour(spec)
    if attach:   # present on the motions named (node path, or node and target) and where they start
        from .robot.spec import attach_parts
        attach_parts(c, arm, attach, list(compiled.graph.segment_names))
    verify = _verify(c, doc.get("verify", {}))
    return Scenario(path=p, name=name, environment=environment, radius=radius, step=step, segments=[],
                    start=spec.start, next={}, verify=verify, warnings=unused(spec.tree, spec.motions, spec.outcomes),
                    spheres=spheres, clearance=clearance, arm=arm, behaviour=compiled, behaviour_spec=spec)


def _robot(c: _Checker, value: Any) -> tuple[list[tuple[tuple[float, float, float], float]], float]:
    """The gripper: one sphere (``radius``) or several (``spheres``), as (offset from the pose, radius);
    and the clearance (metres, default 0)."""
    robot = c.table(value, "robot", ("radius", "spheres", "clearance"))
    clearance = c.length(robot["clearance"], "robot.clearance", zero=True) if "clearance" in robot else 0.0
    return _spheres(c, robot), clearance


def _spheres(c: _Checker, robot: dict) -> list[tuple[tuple[float, float, float], float]]:
    if "radius" not in robot and "spheres" not in robot:
        raise c.fail("robot.radius", _MISSING, "missing (required): give radius (one sphere) or spheres (several)")
    if "radius" in robot and "spheres" in robot:
        raise c.fail("robot", _MISSING, "give radius (one sphere) or spheres (several), not both")
    if "radius" in robot:
        return [((0.0, 0.0, 0.0), c.length(robot["radius"], "robot.radius"))]
    out = []
    for key, sp in _tables(c, robot["spheres"], "robot.spheres", "needs at least one sphere"):
        c.table(sp, key, ("offset", "radius"))
        offset = c.coordinate(c.required(sp, key, "offset"), f"{key}.offset")
        out.append((offset, c.length(c.required(sp, key, "radius"), f"{key}.radius")))
    return out


def _environment(c: _Checker, value: Any, base_dir: Path) -> Environment:
    """[environment]: one source (the single form, keys of that source) or ``[[environment.part]]`` tables.

    The sources and their keys come from the ``register_sources`` plugins (core/sources); each source
    validates its own keys.
    """
    from . import plugins

    table = plugins.sources()
    names = tuple(table)
    allowed = tuple(dict.fromkeys(_ALL_ENV_KEYS + tuple(k for cls in table.values() for k in (cls.name,) + cls.keys)
                                  + ("part", "place")))
    env = c.table(value, "environment", allowed)
    kinds = [k for k in names if k in env]
    if "part" in env:
        for k, v in env.items():
            if k not in ("part", "bounds", "resolution"):
                raise c.fail(f"environment.{k}", v, "unknown key beside [[environment.part]]; allowed: "
                                                    "part, bounds, resolution (the source keys go in a part)")
        bounds, resolution = _frame_keys(c, env)
        parts = []
        for key, item in _tables(c, env["part"], "environment.part", "needs at least one part"):
            found = [k for k in names if k in item]
            if len(found) != 1:
                raise c.fail(key, item, f"set exactly one source ({', '.join(names)}); got "
                                        f"{' and '.join(found) if found else 'none'}")
            parts.append(_part(c, table[found[0]], item, key, base_dir))
        return _composed(parts, bounds, resolution)
    if not kinds:
        raise c.fail("environment", env, f"no environment given; set exactly one of {', '.join(names)} "
                                         f"(or [[environment.part]] tables)")
    if len(kinds) > 1:
        raise c.fail("environment", {k: env[k] for k in kinds},
                     f"two environments given ({' and '.join(kinds)}); set exactly one")
    kind = kinds[0]
    cls = table[kind]
    own = (kind,) + cls.keys
    if "place" in env or ("units" in env and "units" not in own):
        # `place` (or `units` for a source without its own) in the single form: the same as one part, with
        # bounds and resolution (when the part does not take them itself) those of the composed grid
        part_own = (cls.keys if cls.part_keys is None else cls.part_keys)
        frame = {k: env[k] for k in ("bounds", "resolution") if k in env and k not in part_own}
        bounds, resolution = _frame_keys(c, frame)
        item = {k: v for k, v in env.items() if k not in frame}
        return _composed([_part(c, cls, item, "environment", base_dir)], bounds, resolution)
    for k, v in env.items():
        if k not in own:
            raise c.fail(f"environment.{k}", v, f"unknown key for a {kind} environment; allowed: "
                                                f"{', '.join(own + tuple(k for k in ('units', 'place') if k not in own))}")
    src = cls.parse(c, env, "environment", base_dir, False)
    fields = {k: v for k, v in src.environment_fields().items() if k in Environment.__dataclass_fields__}
    return Environment(kind=kind, source=src, **fields)


def _tables(c: _Checker, value: Any, key: str, empty: str) -> Iterator[tuple[str, dict]]:
    """A non-empty list of tables -> (dotted key, table) each, checked one at a time as it is reached
    (``empty``: the message when the list is empty)."""
    items = c.list_(value, key)
    if not items:
        raise c.fail(key, items, empty)
    for i, item in enumerate(items):
        k = f"{key}[{i}]"
        if not isinstance(item, dict):
            raise c.fail(k, item, f"must be a table, got {type(item).__name__}")
        yield k, item


def _composed(parts: list, bounds: tuple | None, resolution: int | None) -> Environment:
    """The composed environment: its parts, and environment.bounds (min, size) / resolution (None: default)."""
    return Environment(kind="composed", parts=parts, bounds_min=bounds[0] if bounds else None,
                       bounds_size=bounds[1] if bounds else None, resolution=resolution)


def _frame_keys(c: _Checker, env: dict) -> tuple[tuple | None, int | None]:
    """environment.bounds -> (min, size) or None, environment.resolution -> int or None."""
    bounds = None
    if "bounds" in env:
        b = c.table(env["bounds"], "environment.bounds", ("min", "size"))
        bounds = (c.coordinate(c.required(b, "environment.bounds", "min"), "environment.bounds.min"),
                  c.length(c.required(b, "environment.bounds", "size"), "environment.bounds.size"))
    resolution = c.pow2(env["resolution"], "environment.resolution") if "resolution" in env else None
    return bounds, resolution


def _part(c: _Checker, cls: type[Source], item: dict, key: str, base_dir: Path):
    """One part (an [[environment.part]] table, or the single form with `place`): source, units, place."""
    from .sources import UNITS, parse_place
    from .sources.compose import Part
    own = (cls.name,) + (cls.keys if cls.part_keys is None else cls.part_keys) + ("units", "place")
    for k, v in item.items():
        if k not in own:
            raise c.fail(_join(key, k), v, f"unknown key for a {cls.name} part; allowed: {', '.join(own)}"
                         + ("" if key.startswith("environment.part") else
                            " (with place or units the single form is one part: bounds and resolution "
                            "are the composed grid's)"))
    units = c.string(item.get("units", "m"), f"{key}.units")
    if units not in UNITS:
        raise c.fail(f"{key}.units", units, f"unknown unit; allowed: {', '.join(UNITS)}")
    place = parse_place(c, item["place"], f"{key}.place") if "place" in item else parse_place(c, {}, key)
    return Part(cls.parse(c, item, key, base_dir, True), UNITS[units], place, key)


def _mesh_environment(c: _Checker, env: dict, base_dir: Path) -> Environment:
    """The single-form mesh environment (kept for callers; the mesh source validates its keys)."""
    from .sources.meshes import MeshSource
    src = MeshSource.parse(c, env, "environment", base_dir, False)
    return Environment(kind="mesh", source=src, **src.environment_fields())


def _env_path(c: _Checker, value: Any, key: str, base_dir: Path) -> Path:
    s = c.string(value, key, nonempty=True)
    # Relative to the scenario file, not the working directory, so scenarios are portable.
    path = (base_dir / s).resolve()
    if not path.exists():
        raise c.fail(key, value, f"file not found (looked for {path})")
    if not path.is_file():
        raise c.fail(key, value, f"not a regular file ({path})")
    return path


def _segments(c: _Checker, value: Any, arm: Any = None, base_dir: Path | None = None) -> list[Segment]:
    items = c.list_(value, "motion.segment")
    if not items:
        raise c.fail("motion.segment", items, "at least one segment is required")
    segments: list[Segment] = []
    first_index: dict[str, int] = {}
    for i, item in enumerate(items):
        key = f"motion.segment[{i}]"
        c.table(item, key, ("name", "joints", "joints_csv") if arm is not None else ("name", "waypoints"))
        # Names are free text on purpose: they are never spliced into model text unsanitised.
        name = c.string(c.required(item, key, "name"), f"{key}.name", nonempty=True)
        if name in first_index:
            raise c.fail(f"{key}.name", name, f"duplicate segment name (also motion.segment[{first_index[name]}])")
        first_index[name] = i
        if arm is not None:
            segments.append(Segment(name=name, waypoints=_joint_waypoints(c, item, key, arm, base_dir or Path("."))))
            continue
        wps = c.list_(c.required(item, key, "waypoints"), f"{key}.waypoints")
        if len(wps) < 2:
            raise c.fail(f"{key}.waypoints", wps, "a polyline needs at least two points")
        pts = [c.coordinate(w, f"{key}.waypoints[{j}]") for j, w in enumerate(wps)]
        segments.append(Segment(name=name, waypoints=np.array(pts, dtype=float).reshape(-1, 3)))
    return segments


def _joint_waypoints(c: _Checker, item: dict, key: str, arm: Any, base_dir: Path) -> np.ndarray:
    """An arm segment's waypoints (k, D): ``joints = [[...], ...]`` radians/metres in the URDF's actuated
    joint order, or ``joints_csv`` (a header of joint names); each within the joint limits."""
    from .robot.trajectory import check_limits, read_joints_csv
    names = arm.arm.joints
    if ("joints" in item) == ("joints_csv" in item):
        raise c.fail(f"{key}.joints", _MISSING, "give joints (a list of waypoints) or joints_csv (a file), one of them")
    if "joints_csv" in item:
        path = _env_path(c, item["joints_csv"], f"{key}.joints_csv", base_dir)
        try:
            q = read_joints_csv(path, names, str(item["joints_csv"]))
        except InputError as exc:
            raise c.fail(f"{key}.joints_csv", item["joints_csv"], str(exc)) from None
        where = f"{key}.joints_csv"
    else:
        rows = c.list_(item["joints"], f"{key}.joints")
        out = []
        for j, row in enumerate(rows):
            rk = f"{key}.joints[{j}]"
            vals = c.list_(row, rk)
            if len(vals) != len(names):
                raise c.fail(rk, vals, f"needs {len(names)} values, one per actuated joint ({', '.join(names)})")
            out.append([c.number(v, f"{rk}[{i}]") for i, v in enumerate(vals)])
        q = np.array(out, dtype=float).reshape(-1, len(names))
        where = f"{key}.joints"
    if len(q) < 2:
        raise c.fail(where, q.tolist(), "a segment needs at least two waypoints")
    check_limits(arm.arm, q, where, c.file)
    return q


def _behaviour(c: _Checker, value: Any, segments: list[Segment]) -> tuple[str, dict[str, list[str]]]:
    names = [s.name for s in segments]
    known = set(names)
    # Default: file order, once; the last segment has no successor.
    default_next = {n: ([names[i + 1]] if i + 1 < len(names) else []) for i, n in enumerate(names)}
    if value is _MISSING:
        return names[0], default_next
    if isinstance(value, dict):
        for k in ("main", "motion_failure", "blackboard", "motions", "outcomes"):
            if k in value:  # a tree's key without the tree
                raise c.fail(_join("behaviour", k), value[k], "only used with a behaviour tree: add "
                             "behaviour.tree = \"task.xml\"")
    beh = c.table(value, "behaviour", ("start", "next"))
    start = names[0]
    if "start" in beh:
        start = c.string(beh["start"], "behaviour.start")
        if start not in known:
            raise c.fail("behaviour.start", start, "names no segment")
    if "next" not in beh:
        return start, default_next
    table = beh["next"]
    if not isinstance(table, dict):
        raise c.fail("behaviour.next", table, f"must be a table, got {type(table).__name__}")
    nxt: dict[str, list[str]] = {n: [] for n in names}
    for src, targets in table.items():
        key = _join("behaviour.next", src)
        if src not in known:
            raise c.fail(key, targets, f"key {src!r} names no segment")
        c.list_(targets, key)
        seen: list[str] = []
        for j, t in enumerate(targets):
            c.string(t, f"{key}[{j}]")
            if t not in known:
                raise c.fail(f"{key}[{j}]", t, "names no segment")
            if t in seen:
                raise c.fail(f"{key}[{j}]", t, "successor listed twice")
            seen.append(t)
        nxt[src] = seen
    return start, nxt


def _check_continuity(c: _Checker, segments: list[Segment], nxt: dict[str, list[str]], explicit: bool) -> None:
    index = {s.name: i for i, s in enumerate(segments)}
    for s in segments:
        end = s.waypoints[-1]
        for j, t in enumerate(nxt[s.name]):
            begin = segments[index[t]].waypoints[0]
            gap = float(np.linalg.norm(begin - end))
            if gap > CONTINUITY_TOL:
                # Point at whatever the user wrote that made t follow s.
                key = (f"{_join('behaviour.next', s.name)}[{j}]" if explicit
                       else f"motion.segment[{index[t]}].waypoints[0]")
                value = t if explicit else begin.tolist()
                raise c.fail(key, value,
                             f"segment {t!r} starts {gap:.6g} m from where its predecessor {s.name!r} ends "
                             f"({begin.tolist()} vs {end.tolist()})")


def _unreachable(segments: list[Segment], start: str, nxt: dict[str, list[str]]) -> list[str]:
    seen = {start}
    queue = deque([start])
    while queue:
        for t in nxt[queue.popleft()]:
            if t not in seen:
                seen.add(t)
                queue.append(t)
    return [_one_line(f"segment {s.name!r} is unreachable from start {start!r} through behaviour.next")
            for s in segments if s.name not in seen]


def _check_verify_value(c: _Checker, k: str, v: Any) -> Any:
    key = f"verify.{k}"
    if k in ("base", "max"):
        return c.pow2(v, key)
    if k in ("backend", "refine", "encoding"):
        return c.string(v, key, nonempty=True)
    return c.positive(v, key)  # timeout


def _verify(c: _Checker, value: Any) -> dict:
    ver = c.table(value, "verify", tuple(VERIFY_DEFAULTS))
    out = {k: _check_verify_value(c, k, v) for k, v in ver.items()}
    if "base" in out and "max" in out and out["base"] > out["max"]:
        raise c.fail("verify.base", out["base"], f"must not exceed verify.max = {out['max']}")
    return out


def resolve_verify(scenario: Scenario, overrides: dict) -> dict:
    """Command-line overrides (None = not given) over the file's [verify] over VERIFY_DEFAULTS.

    ``max`` may stay None, meaning the grid's own resolution. Bad flag values are
    reported with file "command line".
    """
    cli = _Checker("command line")
    filec = _Checker(str(scenario.path))
    given = {k: v for k, v in overrides.items() if v is not None}
    for k, v in given.items():
        if k not in VERIFY_DEFAULTS:
            raise cli.fail(f"verify.{k}", v, f"unknown option; allowed: {', '.join(VERIFY_DEFAULTS)}")
        given[k] = _check_verify_value(cli, k, v)
    merged = {**VERIFY_DEFAULTS, **scenario.verify, **given}
    base, mx = merged["base"], merged["max"]
    if mx is not None and base > mx:
        # Blame the command line if either side of the comparison came from a flag.
        src = cli if ("base" in given or "max" in given) else filec
        raise src.fail("verify.base", base, f"must not exceed verify.max = {mx}")
    return merged
