"""Random differential campaign for URDF arms: every verdict against an independent oracle (yourdfpy + fcl).

    python bench/differential_arm.py [--scenes 40] [--seed 1] [--timeout 60] [--backends explicit,nusmv,bmc]
                                     [--max-res 16,32,64] [--csv bench/results/differential_arm.csv] [--keep DIR]

Every scene is the example UR5 (examples/ur5_cell/ur5.urdf: cylinders and boxes) on a mount with a random yaw
(sometimes a tilt), moving through 1-3 joint-space segments of 2-4 waypoints (large moves, small ones, wrist
swings, one joint alone), with random padding, clearance, cover_radius, ignore_links and sometimes a payload box
on tool0 for some segments; 1-3 boxes are placed from the arm's own geometry along its path: a floor under its
lowest point, a ceiling over its highest, a wall beside it, a post or an overhang at one configuration, each at
a gap drawn from "a few mm inside", "grazing" (0-2 mm), "near" (2-20 mm) or "far". The first box's face is put
on a voxel face of the Max grid by shifting the mount (so its gap is the SOLID voxels' gap, not the box's).
Each scene runs through the CLI (``voxcegar verify --base 4 --max M --json``) on every available backend.

The oracle knows nothing of core/robot: the links' frames come from yourdfpy's parsed joints (origins, axes;
checked against yourdfpy's own ``get_transform``), the shapes are fcl.Box / fcl.Cylinder / fcl.Sphere of the
URDF (payload boxes fixed in tool0's frame on their segments), the SOLID Max voxels are this file's own
rasterisation of the boxes (closed voxel meets closed box, in fractions; checked equal to the tool's grid), one
fcl.Box per box's voxel block. A contact is an fcl distance at most ``g = padding + clearance`` (the padded
shape is the shape grown by a ball). Along each joint-space edge the least distance is found by branch and
bound: no point of any shape moves more than ``D = sum_j |dq_j| R_j`` over an interval (``R_j``: the chain's
joint-origin offsets after joint j plus the largest shape extent, >= the distance of any collision point from
joint j's axis), and the distance is 1-Lipschitz in that motion, so an interval whose ends have distances
``d_a, d_b`` keeps at least ``(d_a + d_b - D) / 2`` everywhere. Intervals are bisected (left first, so the first
contact is the first found) until that bound clears ``g + TOL`` or an end is within ``g - TOL`` (a contact), or
D < 2e-6 m or the budget is spent (then "uncertain": the true least distance is within ``TOL + D/2`` of ``g``).
TOL = 1e-5 m covers fcl's GJK accuracy (about 1e-6 m, measured on cylinder-box gaps).

Judged per run:

- ``wrong SAFE``: SAFE while the oracle has a definite contact (a sampled configuration within g - TOL);
- ``unreal UNSAFE``: the reported link (or payload) at the reported joints is farther than g + 1e-6 m (fcl) from
  the reported voxel, or that voxel is not SOLID;
- ``late contact``: UNSAFE whose contact lies after the oracle's first definite contact on the path (by more
  than 1e-5 m of motion): an earlier real contact was passed over;
- ``oracle clear but UNSAFE``: the oracle certifies the whole path clear while the contact checks out (an
  oracle bug, reported separately);
- per scene, ``disagree``: SAFE vs UNSAFE across backends, or different counterexample lengths, links or
  contact joints (1e-6 rad).

Prints one line per run, the table, the failing runs; writes one CSV row per run. Exit 1 on any wrong verdict,
unreal contact, late contact or disagreement.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

UR5 = ROOT / "examples" / "ur5_cell" / "ur5.urdf"
BACKENDS = ("explicit", "nusmv", "bmc")
SIZE = 1.6
TOL = 3e-5              # fcl's distance accuracy and more (GJK was 8.4e-6 m off at a cylinder's rim): "uncertain"
REPORT_TOL = 1e-6       # the brief's: a reported contact farther than g + this from its voxel is unreal
D_MIN = 2e-6            # bisection stops when no point moves more than this over an interval
D_START = 0.004         # the first subdivision: no point moves more than this between two evaluations
BUDGET = 60_000         # distance evaluations per scene before the rest is "uncertain (budget)"
COLS = ["scene", "kinds", "max", "backend", "verdict", "length", "link", "seconds", "oracle", "oracle_d",
        "oracle_link", "oracle_evals", "judgement", "reason", "padding", "clearance", "cover_radius", "payload",
        "poses", "checks", "motion_ref", "contact_joints", "voxel", "problems", "path"]


# ---------------------------------------------------------------------------------------------- the arm

def rpy_matrix(rpy) -> np.ndarray:
    """URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def axis_angle(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


@dataclass
class Geom:
    kind: str                 # box | cylinder | sphere
    dims: tuple               # box: size (3); cylinder: (radius, length); sphere: (radius,)
    origin: np.ndarray        # (4, 4) in the link frame

    def extent(self) -> float:
        """The farthest point of the shape from its link's origin, bounded."""
        t = float(np.linalg.norm(self.origin[:3, 3]))
        if self.kind == "box":
            return t + 0.5 * float(np.linalg.norm(self.dims))
        if self.kind == "cylinder":
            return t + math.hypot(self.dims[0], 0.5 * self.dims[1])
        return t + self.dims[0]

    def fcl(self):  # type: ignore[no-untyped-def]
        import fcl
        if self.kind == "box":
            return fcl.Box(*self.dims)
        if self.kind == "cylinder":
            return fcl.Cylinder(*self.dims)
        return fcl.Sphere(self.dims[0])

    def support(self, F: np.ndarray, u: np.ndarray) -> float:
        """max over the shape posed at F (shape frame in the world) of x . u."""
        R, c = F[:3, :3], F[:3, 3]
        if self.kind == "box":
            return float(c @ u + 0.5 * np.abs(R.T @ u) @ np.asarray(self.dims))
        if self.kind == "cylinder":
            a = float(R[:, 2] @ u)
            return float(c @ u + 0.5 * self.dims[1] * abs(a) + self.dims[0] * math.sqrt(max(0.0, 1 - a * a)))
        return float(c @ u + self.dims[0])


class Arm:
    """yourdfpy's parse of the URDF; frames computed here from its joints (checked against yourdfpy)."""

    def __init__(self, path: Path) -> None:
        import yourdfpy
        self.urdf = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False,
                                       build_collision_scene_graph=False, load_collision_meshes=False)
        self.joints = list(self.urdf.actuated_joint_names)
        self.by_child = {j.child: j for j in self.urdf.robot.joints}
        self.links = [ln.name for ln in self.urdf.robot.links]
        self.geoms: dict[str, list[Geom]] = {}
        for ln in self.urdf.robot.links:
            gs = []
            for c in ln.collisions:
                g = c.geometry
                o = np.eye(4) if c.origin is None else np.asarray(c.origin, float)
                if g.box is not None:
                    gs.append(Geom("box", tuple(float(v) for v in g.box.size), o))
                elif g.cylinder is not None:
                    gs.append(Geom("cylinder", (float(g.cylinder.radius), float(g.cylinder.length)), o))
                elif g.sphere is not None:
                    gs.append(Geom("sphere", (float(g.sphere.radius),), o))
                else:
                    raise ValueError(f"{ln.name}: only boxes, cylinders and spheres in this oracle")
            self.geoms[ln.name] = gs
        self.lower = np.array([self.urdf.joint_map[j].limit.lower for j in self.joints])
        self.upper = np.array([self.urdf.joint_map[j].limit.upper for j in self.joints])

    def chain(self, link: str) -> list:
        out = []
        while link in self.by_child:
            j = self.by_child[link]
            out.append(j)
            link = j.parent
        return out[::-1]

    def frames(self, q, base: np.ndarray) -> dict[str, np.ndarray]:
        qd = dict(zip(self.joints, np.asarray(q, float), strict=True))
        out = {self.urdf.base_link: base}
        todo = [ln for ln in self.links if ln != self.urdf.base_link]
        while todo:
            rest = []
            for ln in todo:
                j = self.by_child[ln]
                if j.parent not in out:
                    rest.append(ln)
                    continue
                T = out[j.parent] @ (np.eye(4) if j.origin is None else np.asarray(j.origin, float))
                if j.type in ("revolute", "continuous"):
                    M = np.eye(4)
                    M[:3, :3] = axis_angle(j.axis, qd[j.name])
                    T = T @ M
                elif j.type == "prismatic":
                    M = np.eye(4)
                    M[:3, 3] = np.asarray(j.axis, float) / np.linalg.norm(j.axis) * qd[j.name]
                    T = T @ M
                out[ln] = T
            todo = rest
        return out

    def yourdfpy_frames(self, q, base: np.ndarray) -> dict[str, np.ndarray]:
        u = self.urdf
        u.update_cfg(dict(zip(self.joints, np.asarray(q, float), strict=True)))
        return {ln: base @ u.get_transform(ln, u.base_link) for ln in self.links}

    def reach(self, links: list[str], extra: dict[str, float]) -> np.ndarray:
        """R_j per actuated joint: >= the distance from joint j's axis of any point of the shapes of ``links``
        (plus ``extra[link]``: a payload's extent in that link's frame), for every configuration."""
        R = np.zeros(len(self.joints))
        for ln in links:
            ext = max([g.extent() for g in self.geoms.get(ln, [])] + [extra.get(ln, 0.0), 0.0])
            ch = self.chain(ln)
            for k, j in enumerate(ch):
                if j.name not in self.joints:
                    continue
                # joint j's origin -> the link origin: the offsets of the joints after it on the chain
                off = sum(float(np.linalg.norm(np.asarray(jj.origin, float)[:3, 3])) for jj in ch[k + 1:])
                i = self.joints.index(j.name)
                R[i] = max(R[i], off + ext)
        return R


# ---------------------------------------------------------------------------------------------- the scenes

@dataclass
class Scene:
    index: int
    max_res: int
    mount_t: np.ndarray
    mount_rpy: np.ndarray
    segments: list[np.ndarray]            # each (k, 6)
    step: float
    padding: float
    clearance: float
    cover_radius: float | None
    ignore: list[str]
    payload: tuple | None                 # (lo (3,), hi (3,), segment indices) in tool0's frame
    boxes: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)

    @property
    def base(self) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3] = rpy_matrix(self.mount_rpy)
        m[:3, 3] = self.mount_t
        return m

    @property
    def g(self) -> float:
        return self.padding + self.clearance


def objects_at(arm: Arm, scene: Scene, q, seg: int, frames=None) -> list[tuple[str, Geom, np.ndarray]]:
    """(name, geometry, its world frame) of every checked shape at q on segment ``seg``."""
    F = frames or arm.frames(q, scene.base)
    out = []
    for ln in arm.links:
        if ln in scene.ignore:
            continue
        for g in arm.geoms[ln]:
            out.append((ln, g, F[ln] @ g.origin))
    if scene.payload is not None and seg in scene.payload[2]:
        lo, hi, _ = scene.payload
        o = np.eye(4)
        o[:3, 3] = 0.5 * (lo + hi)
        g = Geom("box", tuple(float(v) for v in hi - lo), o)
        out.append(("part", g, F["tool0"] @ o))
    return out


def _configs(scene: Scene, per_edge: int = 24) -> list[tuple[int, np.ndarray]]:
    out = []
    for s, w in enumerate(scene.segments):
        for a, b in zip(w[:-1], w[1:], strict=True):
            for t in np.linspace(0.0, 1.0, per_edge + 1):
                out.append((s, a + t * (b - a)))
    return out


GAPS = {"inside": (-0.006, -0.0005), "graze": (0.0, 0.002), "near": (0.002, 0.02), "far": (0.02, 0.1)}


def random_scene(arm: Arm, rng: np.random.Generator, index: int, max_res: tuple[int, ...]) -> Scene:
    M = int(rng.choice(max_res))
    yaw = float(rng.uniform(-math.pi, math.pi)) if rng.random() < 0.7 else 0.0
    tilt = rng.uniform(-0.25, 0.25, 2) if rng.random() < 0.2 else np.zeros(2)
    rpy = np.array([tilt[0], tilt[1], yaw])
    mount = np.array([0.8, 0.8, float(rng.uniform(0.35, 0.65))]) + np.r_[rng.uniform(-0.1, 0.1, 2), 0.0]
    step = float(rng.choice([0.01, 0.02, 0.03]))
    q = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-2.2, -0.8), rng.uniform(0.6, 2.2),
                  rng.uniform(-2.6, -0.6), rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi)])
    if rng.random() < 0.3:   # the elbow the other way
        q[1], q[2] = rng.uniform(-2.4, -1.2), rng.uniform(-2.2, -0.6)
    segments = []
    for _ in range(int(rng.integers(1, 4))):
        w = [q]
        for _ in range(int(rng.integers(1, 4))):
            kind = rng.choice(["large", "small", "wrist", "single"])
            if kind == "large":
                dq = rng.uniform(-0.5, 0.5, 6) * np.array([1.5, 1, 1, 1.2, 1.5, 1.5])
            elif kind == "small":
                dq = rng.uniform(-0.05, 0.05, 6)
            elif kind == "wrist":
                dq = np.r_[np.zeros(3), rng.uniform(-0.6, 0.6), rng.uniform(-2.0, 2.0, 2)]
            else:
                dq = np.zeros(6)
                dq[int(rng.integers(6))] = rng.uniform(-1.0, 1.0)
            nq = np.clip(w[-1] + dq, arm.lower + 0.01, arm.upper - 0.01)
            w.append(np.round(nq, 6))
        segments.append(np.array(w))
        q = segments[-1][-1]
    # keep the poses few: no point of the arm moves more than ~ 1.1 m per radian of pan (and less elsewhere)
    R = arm.reach([ln for ln in arm.links], {"tool0": 0.25})
    total = sum(float((np.abs(np.diff(w, axis=0)) @ R).sum()) for w in segments)
    if total / step > 400:
        step = float(np.ceil(total / 400 * 1000) / 1000)
    padding = 0.0 if rng.random() < 0.5 else float(rng.uniform(0.002, 0.015))
    clearance = 0.0 if rng.random() < 0.5 else float(rng.uniform(0.002, 0.02))
    cover = None if rng.random() < 0.5 else float(rng.choice([0.04, 0.06, 0.1, 0.15]))
    ignore = ["base_link"] + (["shoulder_link"] if rng.random() < 0.2 else [])
    if rng.random() < 0.2:
        ignore.append("wrist_1_link")
    payload = None
    if rng.random() < 0.4:
        half = rng.uniform(0.01, 0.04, 2)
        lo = np.round(np.r_[-half, rng.uniform(0.02, 0.06)], 4)
        hi = np.round(np.r_[half, lo[2] + rng.uniform(0.04, 0.18)], 4)
        segs = sorted({int(i) for i in rng.choice(len(segments), int(rng.integers(1, len(segments) + 1)),
                                                  replace=False)})
        payload = (lo, hi, segs)
    sc = Scene(index, M, mount, rpy, segments, step, round(padding, 5), round(clearance, 5), cover, ignore, payload)
    place_boxes(arm, sc, rng)
    return sc


def _path_distance(arm: Arm, sc: Scene, lo, hi, confs) -> float:
    """The least fcl distance over the sampled configurations from the checked shapes to the box [lo, hi]
    (-1 when they meet at some sample)."""
    import fcl
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    box = fcl.CollisionObject(fcl.Box(*(hi - lo)), fcl.Transform(np.eye(3), 0.5 * (lo + hi)))
    best = math.inf
    for s, q in confs:
        for _, g, F in objects_at(arm, sc, q, s):
            o = fcl.CollisionObject(g.fcl(), fcl.Transform(F[:3, :3], F[:3, 3]))
            d = fcl.distance(o, box, fcl.DistanceRequest(), fcl.DistanceResult())
            if d < 0:
                return -1.0
            best = min(best, d)
    return best


def _solid_box(lo, hi, M: int) -> tuple[np.ndarray, np.ndarray] | None:
    blk = voxel_block(lo, hi, M)
    if blk is None:
        return None
    vs = SIZE / M
    return (np.array([b[0] for b in blk]) * vs, (np.array([b[1] for b in blk]) + 1) * vs)


def place_boxes(arm: Arm, sc: Scene, rng: np.random.Generator) -> None:
    """1-3 boxes from the arm's own geometry along its path (see the module's doc). Each box is then moved
    along its face's normal until its least distance to every checked shape over the path (sampled, 24 per
    edge) is the gap drawn (a negative gap: that far past the first touch); the first box's face lies on a
    voxel face of the Max grid and the mount moves instead, so that gap is the SOLID voxels' own."""
    vs = SIZE / sc.max_res
    n = int(rng.integers(1, 4))
    confs = _configs(sc)
    for k in range(n):
        kind = str(rng.choice(["floor", "ceiling", "wall", "post", "post", "overhang"]))
        gap_kind = str(rng.choice(["inside", "graze", "graze", "near", "near", "far"]))
        gap = float(rng.uniform(*GAPS[gap_kind]))
        if rng.random() < 0.7:   # most gaps from the padded shape's clearance envelope (g = padding + clearance)
            gap += sc.g
        if kind in ("floor", "ceiling", "wall"):
            if kind == "floor":
                u = np.array([0.0, 0.0, -1.0])
            elif kind == "ceiling":
                u = np.array([0.0, 0.0, 1.0])
            else:
                u = np.zeros(3)
                u[int(rng.integers(2))] = float(rng.choice([-1.0, 1.0]))
            reach, where = -np.inf, ""
            for s, q in confs:
                for name, g, F in objects_at(arm, sc, q, s):
                    v = g.support(F, u)
                    if v > reach:
                        reach, where = v, name
            anchor = None
        else:
            s, q = confs[int(rng.integers(len(confs)))]
            objs = objects_at(arm, sc, q, s)
            prefer = [o for o in objs if o[0] in ("gripper_link", "part", "wrist_3_link", "wrist_2_link")]
            name, g, F = (prefer or objs)[int(rng.integers(len(prefer or objs)))]
            if kind == "post":
                u = np.zeros(3)
                u[int(rng.integers(2))] = float(rng.choice([-1.0, 1.0]))
            else:
                u = np.array([0.0, 0.0, 1.0])
            reach, where = g.support(F, u), name
            anchor = F[:3, 3]
        a = int(np.flatnonzero(u)[0])
        sign = float(u[a])
        face = sign * (reach + max(gap, 0.0))    # the face's coordinate along axis a (facing the arm)
        inset = 0.0
        if k == 0:
            plane = min(max(round(face / vs) * vs, 2 * vs), SIZE - 2 * vs)
            sc.mount_t = sc.mount_t.copy()
            sc.mount_t[a] += plane - face
            face = plane
            inset = 0.25 * vs      # the box stops a quarter voxel short of the plane: its SOLID face is the plane
        lo, hi = np.zeros(3), np.zeros(3)
        thick = float(rng.uniform(0.03, 0.12))
        if sign > 0:
            lo[a], hi[a] = face + inset, face + inset + thick
        else:
            lo[a], hi[a] = face - inset - thick, face - inset
        for b in (b for b in range(3) if b != a):
            if anchor is None:
                lo[b], hi[b] = 0.0, SIZE
            else:
                w = float(rng.uniform(0.01, 0.08)) if kind == "post" else float(rng.uniform(0.04, 0.15))
                lo[b], hi[b] = anchor[b] - w, anchor[b] + w
        if kind == "post":   # a vertical post: down from the anchor's height, a little above it
            lo[2], hi[2] = anchor[2] - float(rng.uniform(0.05, 0.4)), anchor[2] + float(rng.uniform(0.0, 0.15))
        lo, hi = np.clip(lo, 0.0, SIZE), np.clip(hi, 0.0, SIZE)
        if np.any(hi <= lo):
            continue
        # measure and move: the box (or, for the first, the arm) along u until the gap is the one drawn
        target = max(gap, 0.0)
        for _ in range(8):
            meas = _solid_box(lo, hi, sc.max_res) if k == 0 else (lo, hi)
            if meas is None:
                break
            d = _path_distance(arm, sc, *meas, confs)
            delta = 0.02 if d < 0 else target - d     # > 0: the box must go farther (along u)
            if abs(delta) < 2e-6:
                break
            if k == 0:
                sc.mount_t = sc.mount_t - u * delta
            else:
                lo, hi = lo + u * delta, hi + u * delta
        if k > 0 and gap >= 0:   # its SOLID face on the next voxel plane beyond: the voxels' gap is in [gap, gap + vs)
            if sign > 0:
                shift = (math.ceil(lo[a] / vs - 1e-9) + 0.25) * vs - lo[a]
            else:
                shift = (math.floor(hi[a] / vs + 1e-9) - 0.25) * vs - hi[a]
            lo, hi = lo + np.eye(3)[a] * shift, hi + np.eye(3)[a] * shift
        if gap < 0:   # past the first touch
            if k == 0:
                sc.mount_t = sc.mount_t - u * gap
            else:
                lo, hi = lo + u * gap, hi + u * gap
        lo, hi = np.clip(lo, 0.0, SIZE), np.clip(hi, 0.0, SIZE)
        if np.any(hi <= lo):
            continue
        sc.boxes.append((np.round(lo, 9), np.round(hi, 9)))
        sc.kinds.append(f"{kind}:{gap_kind}({gap * 1000:.1f}mm,{where})")


def write_scene(sc: Scene, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    if not (folder / "ur5.urdf").exists():
        shutil.copy(UR5, folder / "ur5.urdf")

    def v(x) -> str:
        return "[" + ", ".join(repr(float(t)) for t in x) + "]"

    boxes = ", ".join(f"{{min = {v(lo)}, max = {v(hi)}}}" for lo, hi in sc.boxes)
    lines = [f'name = "arm differential {sc.index}"', "[environment]", f"boxes = [{boxes}]",
             f"bounds = {{min = [0.0, 0.0, 0.0], size = {SIZE}}}", f"resolution = {sc.max_res}", "[robot]",
             'urdf = "ur5.urdf"', f"mount = {{ translate = {v(sc.mount_t)}, rotate = {v(sc.mount_rpy)} }}",
             "ignore_links = [" + ", ".join(f'"{n}"' for n in sc.ignore) + "]"]
    if sc.padding:
        lines.append(f"padding = {sc.padding!r}")
    if sc.clearance:
        lines.append(f"clearance = {sc.clearance!r}")
    if sc.cover_radius is not None:
        lines.append(f"cover_radius = {sc.cover_radius!r}")
    if sc.payload is not None:
        lo, hi, segs = sc.payload
        lines += ["[[robot.attach]]", 'name = "part"', 'link = "tool0"',
                  "segments = [" + ", ".join(f'"s{i}"' for i in segs) + "]",
                  f"boxes = [{{ min = {v(lo)}, max = {v(hi)} }}]"]
    lines += ["[motion]", f"step = {sc.step!r}"]
    for i, w in enumerate(sc.segments):
        lines += ["[[motion.segment]]", f'name = "s{i}"', "joints = [" + ", ".join(v(q) for q in w) + "]"]
    p = folder / f"arm_{sc.index:04d}.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


# ---------------------------------------------------------------------------------------------- the oracle

def voxel_block(lo, hi, M: int) -> tuple[tuple[int, int], ...] | None:
    """The SOLID voxels of a box (closed voxel meets closed box), per axis (i0, i1) inclusive, or None."""
    per = Fraction(M) / Fraction(SIZE)
    out = []
    for a in range(3):
        ulo, uhi = Fraction(float(lo[a])) * per, Fraction(float(hi[a])) * per
        i0, i1 = max(0, math.ceil(ulo) - 1), min(M - 1, math.floor(uhi))
        if i1 < i0:
            return None
        out.append((i0, i1))
    return tuple(out)


def refined_distance(g: Geom, F: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The distance from the shape posed at F to the box [lo, hi], by brute force: a grid over the shape's
    solid parametrisation (box: its three coordinates; cylinder: radius fraction, angle, height; sphere: the
    same in spherical terms) refined by Nelder-Mead from the best few points. An upper bound on the true
    distance (every point evaluated is a point of the shape), accurate to about 1e-10 m where fcl's GJK can be
    1e-5 m off (measured: a cylinder's rim near a voxel's edge)."""
    from scipy.optimize import minimize
    R, c = F[:3, :3], F[:3, 3]

    def point(x: np.ndarray) -> np.ndarray:
        x = np.clip(x, -1.0, 1.0)
        if g.kind == "box":
            p = 0.5 * np.asarray(g.dims) * x
        elif g.kind == "cylinder":
            r, L = g.dims
            rho = r * 0.5 * (x[0] + 1)
            th = math.pi * x[1]
            p = np.array([rho * math.cos(th), rho * math.sin(th), 0.5 * L * x[2]])
        else:
            rr = g.dims[0] * 0.5 * (x[0] + 1)
            th, ph = math.pi * x[1], 0.5 * math.pi * x[2]
            p = rr * np.array([math.cos(ph) * math.cos(th), math.cos(ph) * math.sin(th), math.sin(ph)])
        return R @ p + c

    def dist(x: np.ndarray) -> float:
        p = point(x)
        return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - p, p - hi))))

    grid = np.stack(np.meshgrid(*[np.linspace(-1, 1, n) for n in (5, 73, 25)], indexing="ij"), -1).reshape(-1, 3)
    if g.kind == "box":
        grid = np.stack(np.meshgrid(*[np.linspace(-1, 1, 21)] * 3, indexing="ij"), -1).reshape(-1, 3)
    vals = np.array([dist(x) for x in grid])
    best = float(vals.min())
    for i in np.argsort(vals)[:4]:
        r = minimize(dist, grid[i], method="Nelder-Mead",
                     options={"xatol": 1e-12, "fatol": 1e-15, "maxiter": 20000, "maxfev": 20000})
        best = min(best, float(r.fun))
    return best


class Oracle:
    def __init__(self, arm: Arm, sc: Scene) -> None:
        import fcl
        self.fcl, self.arm, self.sc = fcl, arm, sc
        self.vs = SIZE / sc.max_res
        self.blocks = [b for b in (voxel_block(lo, hi, sc.max_res) for lo, hi in sc.boxes) if b is not None]
        self.obst = []
        for blk in self.blocks:
            lo = np.array([blk[a][0] for a in range(3)]) * self.vs
            hi = (np.array([blk[a][1] for a in range(3)]) + 1) * self.vs
            self.obst.append(fcl.CollisionObject(fcl.Box(*(hi - lo)), fcl.Transform(np.eye(3), 0.5 * (lo + hi))))
        self._geom: dict[int, Any] = {}
        self.evals = 0
        checked = [ln for ln in arm.links if ln not in sc.ignore]
        extra = {}
        if sc.payload is not None:
            lo, hi, _ = sc.payload
            extra["tool0"] = float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))
        self.R = arm.reach(checked + (["tool0"] if extra else []), extra)

    def occupancy(self) -> np.ndarray:
        occ = np.zeros((self.sc.max_res,) * 3, dtype=bool)
        for (x0, x1), (y0, y1), (z0, z1) in self.blocks:
            occ[x0:x1 + 1, y0:y1 + 1, z0:z1 + 1] = True
        return occ

    def _obj(self, g: Geom, F: np.ndarray):  # type: ignore[no-untyped-def]
        key = id(g)
        if key not in self._geom:
            self._geom[key] = g.fcl()
        return self.fcl.CollisionObject(self._geom[key], self.fcl.Transform(F[:3, :3], F[:3, 3]))

    def distance(self, q, seg: int) -> tuple[float, str]:
        """The least fcl distance from the checked shapes to the SOLID voxels (<= 0: they meet) and the link."""
        self.evals += 1
        best, who = math.inf, ""
        fcl = self.fcl
        for name, g, F in objects_at(self.arm, self.sc, q, seg):
            o = self._obj(g, F)
            for b in self.obst:
                d = fcl.distance(o, b, fcl.DistanceRequest(), fcl.DistanceResult())
                if d < best:
                    best, who = d, name
        return (min(best, 0.0) if best < 0 else best), who

    def sweep(self) -> dict[str, Any]:
        """Branch and bound over every edge: {status: contact|uncertain|clear, s (path parameter of the first
        contact: segment + edge + t), q, link, d_min (least sampled distance), lb (least certified bound)}."""
        g = self.sc.g
        out: dict[str, Any] = {"status": "clear", "s": None, "q": None, "link": "", "d_min": math.inf,
                               "lb": math.inf, "budget": False}
        s_base = 0
        for si, w in enumerate(self.sc.segments):
            for ei, (a, b) in enumerate(zip(w[:-1], w[1:], strict=True)):
                dq = b - a
                Dtot = float(np.abs(dq) @ self.R)
                n0 = max(1, int(math.ceil(Dtot / D_START)))
                ts = np.linspace(0.0, 1.0, n0 + 1)
                ds = [self.distance(a + t * dq, si) for t in ts]
                stack = [(ts[i], ds[i], ts[i + 1], ds[i + 1]) for i in range(n0)][::-1]
                while stack:
                    ta, da, tb, db = stack.pop()
                    for t, (d, who) in ((ta, da), (tb, db)):
                        if d < out["d_min"]:
                            out["d_min"], out["link"] = d, who
                        if d <= g - TOL:
                            out.update(status="contact", s=s_base + ei + t, q=a + t * dq, link=who, d_at=d)
                            return out
                    D = (tb - ta) * Dtot
                    lb = 0.5 * (da[0] + db[0] - D)
                    if lb > g + TOL:
                        continue
                    if D < D_MIN or self.evals > BUDGET:
                        out["status"] = "uncertain"
                        out["budget"] = out["budget"] or self.evals > BUDGET
                        out["lb"] = min(out["lb"], lb)
                        continue
                    tm = 0.5 * (ta + tb)
                    dm = self.distance(a + tm * dq, si)
                    stack += [(tm, dm, tb, db), (ta, da, tm, dm)]
                    out["lb"] = min(out["lb"], lb)
            s_base += len(w) - 1
        return out

    def contact_distance(self, link: str, q, seg: int, voxel) -> float:
        """fcl distance from ``link``'s shapes (or the payload, 'part') at q to the closed voxel box."""
        fcl = self.fcl
        lo = np.asarray(voxel, float) * self.vs
        v = fcl.CollisionObject(fcl.Box(self.vs, self.vs, self.vs), fcl.Transform(np.eye(3), lo + 0.5 * self.vs))
        best = math.inf
        for name, g, F in objects_at(self.arm, self.sc, q, seg):
            if name == link:
                d = fcl.distance(self._obj(g, F), v, fcl.DistanceRequest(), fcl.DistanceResult())
                if 0 <= d <= self.sc.g + TOL:   # GJK's own error can exceed 1e-6 m here: measure it again
                    d = min(d, refined_distance(g, F, lo, lo + self.vs))
                best = min(best, d)
        return max(best, 0.0) if best >= 0 else 0.0

    def locate(self, seg: int, q) -> tuple[float, float]:
        """(path parameter, residual rad) of configuration q on segment ``seg``'s edges."""
        w = self.sc.segments[seg]
        s_base = sum(len(x) - 1 for x in self.sc.segments[:seg])
        best = (math.inf, 0.0)
        for ei, (a, b) in enumerate(zip(w[:-1], w[1:], strict=True)):
            dq = b - a
            t = float(np.clip((np.asarray(q) - a) @ dq / max(float(dq @ dq), 1e-300), 0.0, 1.0))
            r = float(np.abs(a + t * dq - q).max())
            if r < best[0]:
                best = (r, s_base + ei + t)
        return best[1], best[0]

    def motion_between(self, s0: float, s1: float) -> float:
        """A bound on how far any point moves from path parameter s0 to s1 (s0 <= s1)."""
        total, s_base = 0.0, 0
        for w in self.sc.segments:
            for ei, (a, b) in enumerate(zip(w[:-1], w[1:], strict=True)):
                lo, hi = s_base + ei, s_base + ei + 1
                frac = max(0.0, min(hi, s1) - max(lo, s0))
                total += frac * float(np.abs(b - a) @ self.R)
            s_base += len(w) - 1
        return total


# ---------------------------------------------------------------------------------------------- runs

def available_backends(wanted: list[str]) -> tuple[list[str], dict[str, str]]:
    from voxcegar.core import plugins
    ok, why = [], {}
    for b in wanted:
        try:
            cls = plugins.get_backend(b)
            reason = cls.unavailable_reason() if hasattr(cls, "unavailable_reason") else None
        except Exception as exc:  # noqa: BLE001 - any failure to load is "not available"
            reason = str(exc)
        if reason:
            why[b] = str(reason)
        else:
            ok.append(b)
    return ok, why


def judge(sc: Scene, oracle: Oracle, o: dict[str, Any], rep: dict | None, verdict: str) -> list[str]:
    """The problems of one run against the oracle (empty: none)."""
    problems = []
    g = sc.g
    if verdict == "safe" and o["status"] == "contact":
        problems.append(f"wrong SAFE: {o['link']} within {o['d_at']:.3g} m (<= g = {g:.4g}) at s = {o['s']:.6f}, "
                        f"q = {np.round(o['q'], 7).tolist()}")
    if verdict == "unsafe" and rep is not None:
        cex = rep.get("counterexample") or {}
        c = cex.get("contact") or {}
        vox = (cex.get("voxel") or {}).get("index")
        link, joints, segname = c.get("link"), c.get("joints"), c.get("segment")
        if link is None or joints is None or vox is None or segname is None:
            problems.append(f"UNSAFE without a contact report: {c}")
            return problems
        seg = int(str(segname)[1:])
        occ = oracle.occupancy()
        if not occ[tuple(vox)]:
            problems.append(f"unreal UNSAFE: voxel {vox} is not SOLID")
        # the contact is on a step into a pose of the named segment; a payload step may start at the previous
        # segment's last pose (the same configuration): measure on the named segment
        dist = oracle.contact_distance(link, joints, seg, vox)
        if dist > g + REPORT_TOL:
            problems.append(f"unreal UNSAFE: fcl puts {link} at q = {joints} {dist:.6g} m from voxel {vox} "
                            f"(g = {g:.6g})")
        s_t, resid = oracle.locate(seg, joints)
        if resid > 1e-6:
            problems.append(f"contact joints off segment {segname} by {resid:.3g} rad")
        if o["status"] == "contact" and s_t > o["s"]:
            moved = oracle.motion_between(o["s"], s_t)
            if moved > 1e-5:
                problems.append(f"late contact: the oracle meets {o['link']} at s = {o['s']:.6f}, the report at "
                                f"s = {s_t:.6f} (up to {moved * 1000:.3f} mm of motion later)")
        if o["status"] == "clear" and dist <= g + REPORT_TOL:
            problems.append(f"oracle clear but UNSAFE checks out (d = {dist:.3g}): an oracle bug")
    return problems


def run_scene(arm: Arm, sc: Scene, folder: Path, backends: list[str], timeout: float) -> list[dict[str, Any]]:
    import _cli_run
    path = write_scene(sc, folder)
    oracle = Oracle(arm, sc)
    from voxcegar.core.loop import load_problem
    try:
        grid = load_problem(path, sc.max_res).grid
        same = bool(np.array_equal(grid.occupancy, oracle.occupancy()))
    except Exception as exc:  # noqa: BLE001 - a scene the tool refuses is reported as such
        same = False
        print(f"  scene {sc.index}: load_problem failed: {exc}")
    t0 = time.perf_counter()
    o = oracle.sweep()
    t_oracle = time.perf_counter() - t0
    rows = []
    for b in backends:
        r = _cli_run.verify(path, backend=b, base=4, max_res=sc.max_res, timeout=timeout)
        rep = r["report"]
        verdict = r["verdict"]
        problems = [] if same else ["the oracle's SOLID voxels differ from the tool's grid"]
        if verdict == "error":
            problems.append(f"error: {r['note']}")
        problems += judge(sc, oracle, o, rep, verdict)
        cex = (rep or {}).get("counterexample") or {}
        c = cex.get("contact") or {}
        rows.append({
            "scene": sc.index, "kinds": " ".join(sc.kinds), "max": sc.max_res, "backend": b, "verdict": verdict,
            "length": cex.get("length", ""), "link": c.get("link", ""), "seconds": r["wall_s"],
            "oracle": o["status"] + (" (budget)" if o.get("budget") else ""),
            "oracle_d": f"{o['d_min']:.6g}", "oracle_link": o["link"], "oracle_evals": oracle.evals,
            "oracle_s": round(t_oracle, 2),
            "judgement": "WRONG" if problems else "ok", "reason": r["note"] if verdict in ("unknown", "timeout")
            else "", "padding": sc.padding, "clearance": sc.clearance, "cover_radius": sc.cover_radius or "",
            "payload": "" if sc.payload is None else f"segments {sc.payload[2]}",
            "poses": (rep or {}).get("poses", ""), "checks": len((rep or {}).get("iterations", [])),
            "motion_ref": (rep or {}).get("motion_refinements", ""),
            "contact_joints": json.dumps(c.get("joints")) if c.get("joints") else "",
            "voxel": json.dumps((cex.get("voxel") or {}).get("index")) if cex else "",
            "problems": problems, "path": str(path), "_rep": rep})
    # the backends against each other
    decided = [r for r in rows if r["verdict"] in ("safe", "unsafe")]
    if len({r["verdict"] for r in decided}) > 1:
        for r in decided:
            r["problems"].append("disagree: " + ", ".join(f"{x['backend']} {x['verdict']}" for x in decided))
    uns = [r for r in decided if r["verdict"] == "unsafe"]
    if len(uns) > 1:
        ref = uns[0]
        for r in uns[1:]:
            diff = []
            if r["length"] != ref["length"]:
                diff.append(f"length {r['length']} vs {ref['length']} ({ref['backend']})")
            if r["link"] != ref["link"]:
                diff.append(f"link {r['link']} vs {ref['link']}")
            ja, jb = json.loads(r["contact_joints"] or "null"), json.loads(ref["contact_joints"] or "null")
            if ja and jb and float(np.abs(np.subtract(ja, jb)).max()) > 1e-6:
                diff.append(f"contact joints differ by {float(np.abs(np.subtract(ja, jb)).max()):.3g} rad")
            if diff:
                r["problems"].append("disagree with " + ref["backend"] + ": " + "; ".join(diff))
    for r in rows:
        r["judgement"] = "WRONG" if r["problems"] else "ok"
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--first", type=int, default=0, help="start at this scene index (the same scenes as a full run)")
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--backends", default=",".join(BACKENDS))
    ap.add_argument("--max-res", default="16,32,64")
    ap.add_argument("--csv", default=str(HERE / "results" / "differential_arm.csv"))
    ap.add_argument("--keep", default=None, help="write the scenes here (default: a temporary folder)")
    a = ap.parse_args(argv)
    import _common
    from _cli_run import code_version
    max_res = tuple(int(x) for x in a.max_res.split(","))
    backends, missing = available_backends(a.backends.split(","))
    for b, why in missing.items():
        print(f"skipping backend {b}: {why}")
    folder = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="vxarm_"))
    arm = Arm(UR5)
    # the oracle's frames against yourdfpy's own
    rng0 = np.random.default_rng(0)
    for _ in range(5):
        q = rng0.uniform(-3, 3, 6)
        f1, f2 = arm.frames(q, np.eye(4)), arm.yourdfpy_frames(q, np.eye(4))
        assert all(np.allclose(f1[k], f2[k], atol=1e-12) for k in f1), "frames differ from yourdfpy's"
    t0 = time.perf_counter()
    out = Path(a.csv)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    print(f"voxcegar at {code_version(ROOT)}; seed {a.seed}; backends {backends}; timeout {a.timeout:g} s; "
          f"scenes in {folder}", flush=True)
    with out.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLS + ["oracle_s"], extrasaction="ignore")
        w.writeheader()
        for i in range(a.first, a.first + a.scenes):
            rng = np.random.default_rng([a.seed, i])
            sc = random_scene(arm, rng, i, max_res)
            for r in run_scene(arm, sc, folder, backends, a.timeout):
                rows.append(r)
                w.writerow({**r, "problems": " | ".join(r["problems"])})
                fh.flush()
                print(f"[{i}] {r['backend']:8s} M{r['max']:<3d} {r['verdict']:8s} len {r['length']!s:5s} "
                      f"{r['link']!s:14s} {r['seconds']!s:>6s} s | oracle {r['oracle']} d {r['oracle_d']} "
                      f"({r['oracle_link']}, {r['oracle_evals']} evals, {r['oracle_s']} s) | {r['kinds']}"
                      + (f" | {r['reason']}" if r["reason"] else "")
                      + (f"\n      PROBLEM: {' | '.join(r['problems'])}" if r["problems"] else ""), flush=True)
    wall = time.perf_counter() - t0
    print()
    scenes = len({r["scene"] for r in rows})
    summary = []
    for b in backends:
        rb = [r for r in rows if r["backend"] == b]
        c = Counter(r["verdict"] for r in rb)
        summary.append({"backend": b, "runs": len(rb), "safe": c["safe"], "unsafe": c["unsafe"],
                        "unknown": c["unknown"], "timeout": c["timeout"], "error": c["error"],
                        "wrong": sum(r["judgement"] == "WRONG" for r in rb),
                        "seconds": round(sum(float(r["seconds"] or 0) for r in rb), 1)})
    print(_common.table(summary, f"arm differential: {scenes} scenes, seed {a.seed}, {wall:.0f} s",
                        ["backend", "runs", "safe", "unsafe", "unknown", "timeout", "error", "wrong", "seconds"]))
    oc = Counter(r["oracle"] for r in rows if r["backend"] == backends[0])
    print("oracle per scene: " + ", ".join(f"{k} {v}" for k, v in sorted(oc.items())))
    reasons = Counter(r["reason"].split(":")[0][:80] for r in rows if r["verdict"] in ("unknown", "timeout"))
    for k, v in reasons.most_common():
        print(f"  UNKNOWN x{v}: {k}")
    bad = [r for r in rows if r["problems"]]
    for r in bad:
        print(f"WRONG scene {r['scene']} {r['backend']}: {' | '.join(r['problems'])}  ({r['path']})")
    print(f"wrote {out}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
