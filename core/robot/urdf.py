"""Load a URDF arm: its actuated joints and limits, its kinematic tree and its collision shapes.

yourdfpy parses the file (no scene graph, no meshes: visual meshes a URDF names are often absent and are never
needed); collision meshes are read here with trimesh, ``<mesh scale>`` applied. Kinematics (core/robot/
kinematics.py) works on :attr:`Arm.tree`, the joints in parent-before-child order.

Conventions (URDF's): ``rpy`` is roll, pitch, yaw about the fixed X, Y, Z axes, R = Rz(yaw) Ry(pitch) Rx(roll);
a joint's child frame sits at the joint origin; joint axes are normalised (URDF asks for unit vectors).
Every bad input is an :class:`ArmError` of one line naming the file, the thing and the value.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

import numpy as np

from ..errors import InputError

__all__ = ["ArmError", "Shape", "Joint", "Arm", "load_arm", "pose_matrix", "rpy_matrix", "hull_points"]

#: joint types the kinematics handles; URDF's floating and planar joints are refused
ACTUATED = ("revolute", "continuous", "prismatic")


class ArmError(InputError):
    """A URDF arm cannot be loaded as asked (bad file, missing mesh, unsupported joint, unknown link)."""


@dataclass(frozen=True, eq=False)
class Shape:
    """One collision element of a link, in that link's frame (eq=False: arrays do not compare as one bool).

    kind     : "box" | "cylinder" | "sphere" | "mesh"
    origin   : (4, 4) the shape's frame in the link frame (the ``<collision><origin>``)
    size     : box: full edge lengths (x, y, z), metres; cylinder: (radius, length), axis = local z, centred;
               sphere: (radius,); mesh: ()
    vertices : mesh only: (n, 3) float, metres, in the shape frame, ``<mesh scale>`` applied
    faces    : mesh only: (m, 3) int
    """

    kind: str
    link: str
    origin: np.ndarray
    size: tuple[float, ...]
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Joint:
    """One joint of the tree as the kinematics needs it.

    kind   : "revolute" | "continuous" | "prismatic" | "fixed"
    origin : (4, 4) the joint frame in the parent link's frame (the ``<origin>``)
    axis   : (3,) unit vector in the joint frame (zeros for a fixed joint)
    index  : its column in a configuration q (-1 for a fixed joint)
    """

    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    index: int


@dataclass
class Arm:
    """A loaded arm. D = number of actuated joints; q is (n, D) in the order of :attr:`joints`.

    lower, upper : (D,) radians (revolute, continuous: -inf/inf) or metres (prismatic)
    links        : links with collision shapes that are not ignored, in URDF order
    mount        : (4, 4) the base link's frame in the world
    tree         : every joint, parents before children (the kinematics' data)
    """

    name: str
    joints: list[str]
    kinds: list[str]
    lower: np.ndarray
    upper: np.ndarray
    links: list[str]
    shapes: list[Shape]
    mount: np.ndarray
    base_link: str
    tree: list[Joint] = field(default_factory=list, repr=False)
    source: str = ""

    @property
    def dof(self) -> int:
        return len(self.joints)

    def shapes_of(self, link: str) -> list[Shape]:
        return [s for s in self.shapes if s.link == link]


def rpy_matrix(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """(3,) roll, pitch, yaw, radians -> (3, 3) R = Rz(yaw) Ry(pitch) Rx(roll) (fixed axes X, then Y, then Z)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def pose_matrix(xyz: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
                rpy: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)) -> np.ndarray:
    """(3,) metres and (3,) URDF rpy, radians -> (4, 4) homogeneous transform."""
    t = np.eye(4)
    t[:3, :3] = rpy_matrix(rpy)
    t[:3, 3] = np.asarray(xyz, dtype=float)
    return t


def hull_points(shape: Shape) -> np.ndarray:
    """(k, 3) metres in the link frame: points whose convex hull contains the shape.

    Box: its 8 corners; cylinder and sphere: the corners of their bounding box; mesh: its vertices. A convex
    function of the position (a motion coefficient, a distance) is largest over the shape at one of them.
    """
    if shape.kind == "mesh":
        assert shape.vertices is not None
        local = shape.vertices
    else:
        if shape.kind == "box":
            half = np.asarray(shape.size) / 2
        elif shape.kind == "cylinder":
            half = np.array([shape.size[0], shape.size[0], shape.size[1] / 2])
        else:
            half = np.full(3, shape.size[0])
        signs = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)]) * 2.0 - 1.0
        local = signs * half
    return local @ shape.origin[:3, :3].T + shape.origin[:3, 3]


def load_arm(urdf: Path, *, packages: Mapping[str, Path] | None = None,
             mount_translate: Sequence[float] = (0.0, 0.0, 0.0), mount_rpy: Sequence[float] = (0.0, 0.0, 0.0),
             ignore_links: Sequence[str] = (), source: str) -> Arm:
    """Read ``urdf``; ``source`` names it in messages (as the user wrote it).

    packages     : package name -> folder, for ``package://NAME/rest`` mesh URIs (tried first; then a folder
                   NAME above the URDF, then ROS_PACKAGE_PATH)
    mount_*      : the base link's pose in the world, metres and URDF rpy radians
    ignore_links : links whose collision shapes are left out (the base on the table, say)
    """
    try:
        import yourdfpy
        import trimesh  # noqa: F401  (checked here so a missing extra is one message, not a mesh failure)
    except ImportError as exc:
        raise ArmError(f"{source}: loading a URDF arm needs yourdfpy and trimesh: pip install 'voxcegar[arm]' "
                       f"({exc})") from None
    urdf = Path(urdf)
    root = _parse_xml(urdf, source)
    _check_elements(root, source)
    try:
        model = yourdfpy.URDF.load(str(urdf), build_scene_graph=False, build_collision_scene_graph=False,
                                   load_meshes=False, load_collision_meshes=False)
    except (ValueError, KeyError, AttributeError, TypeError, IndexError) as exc:
        raise ArmError(f"{source}: not a valid URDF: {type(exc).__name__}: {exc}") from None
    robot = model.robot
    base, tree = _tree(robot, source)
    names = [j.name for j in sorted((j for j in tree if j.index >= 0), key=lambda j: j.index)]  # URDF order
    if not names:
        raise ArmError(f"{source}: robot '{robot.name}' has no actuated joint (revolute, continuous, prismatic)")
    by_name = {j.name: j for j in robot.joints}
    lower, upper = zip(*(_limits(by_name[n], source) for n in names), strict=True)

    link_names = [link.name for link in robot.links]
    unknown = [n for n in ignore_links if n not in link_names]
    if unknown:
        raise ArmError(f"{source}: ignore_links: no link {unknown[0]!r} in robot '{robot.name}' "
                       f"(links: {', '.join(link_names)})")
    meshes: dict[Path, tuple[np.ndarray, np.ndarray]] = {}
    shapes: list[Shape] = []
    for link in robot.links:
        if link.name in ignore_links:
            continue
        for col in link.collisions:
            shapes.append(_shape(col, link.name, urdf, source, packages or {}, meshes))
    links = [n for n in link_names if any(s.link == n for s in shapes)]
    return Arm(name=robot.name, joints=names, kinds=[by_name[n].type for n in names],
               lower=np.array(lower, dtype=float), upper=np.array(upper, dtype=float), links=links, shapes=shapes,
               mount=pose_matrix(_vector(mount_translate, "mount translate", source),
                                 _vector(mount_rpy, "mount rpy", source)),
               base_link=base, tree=tree, source=source)


def _vector(v: Sequence[float], what: str, source: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ArmError(f"{source}: {what} must be 3 finite numbers, got {list(v)!r}")
    return a


def _parse_xml(urdf: Path, source: str) -> Any:
    """The strict lxml tree (yourdfpy falls back to a recovering parser, which would hide a broken file)."""
    from lxml import etree
    if not urdf.is_file():
        raise ArmError(f"{source}: URDF file not found ({urdf})")
    try:
        return etree.parse(str(urdf), parser=etree.XMLParser(remove_blank_text=True)).getroot()
    except etree.XMLSyntaxError as exc:
        line = f":{exc.lineno}" if getattr(exc, "lineno", None) else ""
        raise ArmError(f"{source}{line}: malformed XML: {exc.msg}") from None
    except OSError as exc:
        raise ArmError(f"{source}: cannot read: {exc}") from None


def _check_elements(root: Any, source: str) -> None:
    """What yourdfpy would trip over with a bare KeyError or AttributeError, named with its line instead."""
    if root.tag != "robot" or not root.get("name"):
        raise ArmError(f"{source}:{root.sourceline}: the root element must be <robot name=...>, got <{root.tag}>")
    seen: dict[tuple[str, str], int] = {}
    for el in root:
        if el.tag not in ("link", "joint"):
            continue
        name = el.get("name")
        if not name:
            raise ArmError(f"{source}:{el.sourceline}: <{el.tag}> without a name")
        if (el.tag, name) in seen:
            raise ArmError(f"{source}:{el.sourceline}: {el.tag} {name!r} is defined twice "
                           f"(first on line {seen[el.tag, name]})")
        seen[el.tag, name] = el.sourceline
        if el.tag == "joint":
            for end in ("parent", "child"):
                sub = el.find(end)
                if sub is None or not sub.get("link"):
                    raise ArmError(f"{source}:{el.sourceline}: joint {name!r} has no <{end} link=...>")
        for col in el.findall("collision"):
            geo = col.find("geometry")
            elems = [g for g in (geo if geo is not None else []) if isinstance(g.tag, str)]  # not comments
            kinds = [g.tag for g in elems]
            if len(kinds) != 1 or kinds[0] not in ("box", "cylinder", "sphere", "mesh"):
                raise ArmError(f"{source}:{col.sourceline}: link {name!r}: <collision> needs a <geometry> with one "
                               f"of <box>, <cylinder>, <sphere>, <mesh>, got {kinds or 'none'}")
            g = elems[0]
            need = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",),
                    "mesh": ("filename",)}[g.tag]
            for attr in need:
                if g.get(attr) is None:
                    raise ArmError(f"{source}:{g.sourceline}: link {name!r}: <{g.tag}> has no {attr!r}")


def _tree(robot: Any, source: str) -> tuple[str, list[Joint]]:
    """The root link and the joints, parents before children; refuses loops, several parents, several roots."""
    links = [link.name for link in robot.links]
    known = set(links)
    parent_of: dict[str, Any] = {}
    for j in robot.joints:
        for end, link in (("parent", j.parent), ("child", j.child)):
            if link not in known:
                raise ArmError(f"{source}: joint {j.name!r}: {end} link {link!r} is not defined")
        if j.child in parent_of:
            raise ArmError(f"{source}: link {j.child!r} has several parents (joints {parent_of[j.child].name!r} "
                           f"and {j.name!r}): a closed loop, not supported")
        if j.mimic is not None:
            raise ArmError(f"{source}: joint {j.name!r} is a mimic joint (of {j.mimic.joint!r}): not supported")
        if j.type not in ACTUATED + ("fixed",):
            raise ArmError(f"{source}: joint {j.name!r} has type {j.type!r}: not supported "
                           f"(revolute, continuous, prismatic, fixed)")
        parent_of[j.child] = j
    roots = [n for n in links if n not in parent_of]
    if len(roots) != 1:
        why = "none (every link has a parent: a closed loop)" if not roots else ", ".join(roots)
        raise ArmError(f"{source}: the links must form one tree with one root link; roots: {why}")
    actuated = [j.name for j in robot.joints if j.type in ACTUATED]
    out = _parents_first([_joint(j, actuated, source) for j in robot.joints], roots[0])
    if len(out) != len(robot.joints):
        stray = sorted(set(parent_of) - {j.child for j in out})
        raise ArmError(f"{source}: links {', '.join(stray)} are not connected to the root link {roots[0]!r} "
                       f"(a closed loop)")
    return roots[0], out


def _parents_first(joints: list[Joint], root: str) -> list[Joint]:
    """Breadth-first from the root, URDF order among siblings; joints the root does not reach are left out."""
    by_parent: dict[str, list[Joint]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    out, frontier = [], [root]
    while frontier:
        nxt = []
        for link in frontier:
            for j in by_parent.get(link, []):
                out.append(j)
                nxt.append(j.child)
        frontier = nxt
    return out


def _joint(j: Any, actuated: list[str], source: str) -> Joint:
    origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)
    if not np.all(np.isfinite(origin)):
        raise ArmError(f"{source}: joint {j.name!r}: <origin> is not finite")
    if j.type == "fixed":
        return Joint(j.name, "fixed", j.parent, j.child, origin, np.zeros(3), -1)
    axis = np.asarray(j.axis, dtype=float)
    norm = float(np.linalg.norm(axis)) if axis.shape == (3,) else 0.0
    if not np.isfinite(norm) or norm < 1e-12:
        raise ArmError(f"{source}: joint {j.name!r}: <axis xyz> must be a nonzero 3-vector, got {axis.tolist()}")
    return Joint(j.name, j.type, j.parent, j.child, origin, axis / norm, actuated.index(j.name))


def _limits(j: Any, source: str) -> tuple[float, float]:
    """(lower, upper) of an actuated joint: radians or metres; continuous joints are unlimited."""
    if j.type == "continuous":
        return -np.inf, np.inf
    if j.limit is None:
        raise ArmError(f"{source}: joint {j.name!r} ({j.type}) has no <limit>: URDF requires one")
    lo = 0.0 if j.limit.lower is None else float(j.limit.lower)  # URDF's defaults
    hi = 0.0 if j.limit.upper is None else float(j.limit.upper)
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
        raise ArmError(f"{source}: joint {j.name!r}: <limit lower={lo!r} upper={hi!r}> is not a finite range")
    return lo, hi


def _shape(col: Any, link: str, urdf: Path, source: str, packages: Mapping[str, Path],
           meshes: dict[Path, tuple[np.ndarray, np.ndarray]]) -> Shape:
    origin = np.eye(4) if col.origin is None else np.asarray(col.origin, dtype=float)
    g = col.geometry
    if g.mesh is not None:
        path = resolve_uri(g.mesh.filename, urdf, packages, f"{source}: link {link!r}: collision mesh")
        if path not in meshes:
            meshes[path] = _read_mesh(path, g.mesh.filename, link, source)
        v, f = meshes[path]
        scale = np.ones(3) if g.mesh.scale is None else np.broadcast_to(np.asarray(g.mesh.scale, float), (3,))
        if not np.all(np.isfinite(scale)):
            raise ArmError(f"{source}: link {link!r}: <mesh scale> is not finite: {scale.tolist()}")
        return Shape("mesh", link, origin, (), v * scale, f)
    if g.box is not None:
        kind, size = "box", tuple(float(s) for s in np.ravel(g.box.size))
        if len(size) != 3:
            raise ArmError(f"{source}: link {link!r}: <box size> needs 3 numbers, got {list(size)}")
    elif g.cylinder is not None:
        kind, size = "cylinder", (float(g.cylinder.radius), float(g.cylinder.length))
    else:
        kind, size = "sphere", (float(g.sphere.radius),)
    if not all(np.isfinite(s) and s >= 0 for s in size):
        raise ArmError(f"{source}: link {link!r}: <{kind}> sizes must be finite and not negative, got {list(size)}")
    return Shape(kind, link, origin, size)


def resolve_uri(uri: str, urdf: Path, packages: Mapping[str, Path], what: str) -> Path:
    """A mesh URI of the URDF -> an existing file; ``what`` starts the message when it is not found.

    ``package://NAME/rest``: ``packages[NAME]/rest``, else ``A/rest`` for a folder A named NAME at or above the
    URDF's folder (or ``A/NAME/rest`` for A at or above it), else ``E/NAME/rest`` (or ``E/rest`` when E is named
    NAME) for each entry E of ROS_PACKAGE_PATH. ``file://`` URIs and plain paths: relative to the URDF's folder.
    """
    here = urdf.resolve().parent
    if uri.startswith("package://"):
        name, _, rest = uri[len("package://"):].partition("/")
        roots: list[Path] = []
        if name in packages:
            roots.append(Path(packages[name]))
        for a in (here, *here.parents):
            roots += [a] if a.name == name else []
            roots += [a / name] if (a / name).is_dir() else []
        for e in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
            if e:
                roots += [Path(e)] if Path(e).name == name else [Path(e) / name]
        for r in roots:
            if (r / rest).is_file():
                return r / rest
        why = (f"looked in {', '.join(str(r / rest) for r in roots)}" if roots else
               f"no package {name!r} in the packages mapping, at or above {here}, or on ROS_PACKAGE_PATH")
        raise ArmError(f"{what} {uri!r} not found ({why})")
    if uri.startswith("file://"):
        parsed = urlparse(uri)
        p = Path(unquote(parsed.netloc + parsed.path))
    else:
        p = Path(uri)
    p = p if p.is_absolute() else here / p
    if not p.is_file():
        raise ArmError(f"{what} {uri!r} not found (looked in {p})")
    return p


def _read_mesh(path: Path, uri: str, link: str, source: str) -> tuple[np.ndarray, np.ndarray]:
    import trimesh
    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as exc:  # trimesh raises many kinds for a file it cannot read; each is bad input here
        raise ArmError(f"{source}: link {link!r}: collision mesh {uri!r} ({path}) cannot be read: "
                       f"{type(exc).__name__}: {exc}") from None
    v = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=float)
    f = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64)
    if len(v) == 0 or not np.all(np.isfinite(v)):
        raise ArmError(f"{source}: link {link!r}: collision mesh {uri!r} ({path}) has no (finite) vertices")
    return v, f
