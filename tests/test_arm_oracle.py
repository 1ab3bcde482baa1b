"""Arm verdicts against an independent brute force: yourdfpy's own forward kinematics and python-fcl.

The scenarios put the example UR5 (gripper pointing down) over boxes placed from its own geometry, so each
verdict is known: a clear motion (SAFE), a floor under the fingers and a post in the gripper's path (UNSAFE), a
floor a few millimetres under the fingers (SAFE or UNKNOWN, never UNSAFE). The oracle samples every segment in
joint space (no joint moves more than step/50 radians between samples; with the UR5's reach under 1.1 m no point
moves more than about step/45 metres), poses each link with yourdfpy (``update_cfg``, ``get_transform``, the mount
applied), and measures the URDF collision shapes (fcl.Box, fcl.Cylinder) against one fcl.Box per SOLID voxel of
the Max grid. Nothing here uses core/robot's kinematics, covers or witnesses.
"""

from __future__ import annotations

import pathlib
import shutil

import numpy as np
import pytest

from conftest import need, require_backend
from workflow import verify
from voxcegar.core.result import Verdict

fcl = need("fcl")
yourdfpy = need("yourdfpy")

UR5 = pathlib.Path(__file__).resolve().parents[1] / "examples" / "ur5_cell" / "ur5.urdf"
MAX = 32                      # voxels of 1.6 / 32 = 0.05 m (z = 0.5 is a voxel face)
VS = 1.6 / MAX
STEP = 0.01
# the gripper straight down; pan turns it on a horizontal circle (every link keeps its height)
Q0 = [0.0, -1.2, 1.2, -1.5707963267948966, -1.5707963267948966, 0.0]
Q1 = [0.5, -1.2, 1.2, -1.5707963267948966, -1.5707963267948966, 0.0]
Q2 = [0.5, -1.0, 1.4, -1.9, -1.5707963267948966, 0.3]
MOUNT_XY = (0.8, 0.8)
FLOOR_XY = ((1.15, 0.8), (1.6, 1.35))     # under the gripper's circle from pan 0 to 0.5, away from the rest


# ------------------------------------------------------------------ the oracle

_URDF = None


def urdf():
    global _URDF
    if _URDF is None:
        _URDF = yourdfpy.URDF.load(str(UR5), build_scene_graph=True, load_meshes=False,
                                   build_collision_scene_graph=False, load_collision_meshes=False)
    return _URDF


def mount(z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (*MOUNT_XY, z)
    return m


def link_shapes(link: str) -> list[tuple[object, np.ndarray]]:
    """(fcl geometry, its frame in the link frame) for each collision element, read by yourdfpy."""
    out = []
    for c in urdf().link_map[link].collisions:
        g = c.geometry
        if g.box is not None:
            geom = fcl.Box(*np.asarray(g.box.size, float))
        elif g.cylinder is not None:
            geom = fcl.Cylinder(float(g.cylinder.radius), float(g.cylinder.length))
        else:
            geom = fcl.Sphere(float(g.sphere.radius))
        out.append((geom, np.eye(4) if c.origin is None else np.asarray(c.origin, float)))
    return out


LINKS = [n for n in ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
                     "wrist_3_link", "gripper_link")]   # base_link is ignored in every scenario


def link_frames(q, base: np.ndarray) -> dict[str, np.ndarray]:
    u = urdf()
    u.update_cfg(dict(zip(u.actuated_joint_names, np.asarray(q, float), strict=True)))
    return {link: base @ u.get_transform(link, u.base_link) for link in LINKS}


def objects(q, base, links=LINKS) -> list[tuple[str, object]]:
    frames = link_frames(q, base)
    out = []
    for link in links:
        for geom, origin in link_shapes(link):
            F = frames[link] @ origin
            out.append((link, fcl.CollisionObject(geom, fcl.Transform(F[:3, :3], F[:3, 3]))))
    return out


def voxel_object(lo: np.ndarray, vs: float):
    return fcl.CollisionObject(fcl.Box(vs, vs, vs), fcl.Transform(np.eye(3), lo + 0.5 * vs))


class Oracle:
    """SOLID voxels of a Max grid as fcl boxes; the least distance from the arm's shapes over a motion."""

    def __init__(self, grid, base: np.ndarray):
        self.base = base
        self.vs = float(grid.voxel_size)
        self.lo = grid.translate + np.argwhere(grid.occupancy) * self.vs
        assert len(self.lo), "no SOLID voxel"
        self.manager = fcl.DynamicAABBTreeCollisionManager()
        self.manager.registerObjects([voxel_object(lo, self.vs) for lo in self.lo])
        self.manager.setup()

    def distance(self, q) -> tuple[float, str]:
        """(least distance (metres, <= 0: contact) from any link shape to any SOLID voxel, that link)."""
        best = (np.inf, "")
        for link, obj in objects(q, self.base):
            cd = fcl.CollisionData()
            self.manager.collide(obj, cd, fcl.defaultCollisionCallback)
            if cd.result.is_collision:
                return 0.0, link
            dd = fcl.DistanceData()
            self.manager.distance(obj, dd, fcl.defaultDistanceCallback)
            if dd.result.min_distance < best[0]:
                best = (float(dd.result.min_distance), link)
        return best

    def sweep(self, segments, step: float = STEP) -> tuple[float, str, np.ndarray]:
        """(least distance over the sampled configurations, the link, that configuration); 0 at the first
        configuration where a shape meets a SOLID voxel (fcl.collide at every sample, no joint moving more than
        step/50 between samples; the distance, which costs far more, at every 25th sample and the ends)."""
        best = (np.inf, "", None)
        for w in segments:
            w = np.asarray(w, float)
            for a, b in zip(w[:-1], w[1:], strict=True):
                n = max(1, int(np.ceil(np.abs(b - a).max() / (step / 50))))
                for k in range(n + 1):
                    q = a + (k / n) * (b - a)
                    hit = self.contact(q)
                    if hit is not None:
                        return 0.0, hit, q
                    if k % 25 == 0 or k == n:
                        d, link = self.distance(q)
                        if d < best[0]:
                            best = (d, link, q)
        return best

    def contact(self, q) -> str | None:
        """The first link whose shapes meet a SOLID voxel at q, or None."""
        for link, obj in objects(q, self.base):
            cd = fcl.CollisionData()
            self.manager.collide(obj, cd, fcl.defaultCollisionCallback)
            if cd.result.is_collision:
                return link
        return None


def link_voxel_distance(q, base, link: str, voxel, translate, vs) -> float:
    """fcl distance from ``link``'s shapes at configuration q to the voxel's closed box (0 when they meet)."""
    v = voxel_object(np.asarray(translate, float) + np.asarray(voxel, float) * vs, vs)
    best = np.inf
    for _, obj in objects(q, base, [link]):
        if fcl.collide(obj, v, fcl.CollisionRequest(), fcl.CollisionResult()):
            return 0.0
        best = min(best, fcl.distance(obj, v, fcl.DistanceRequest(), fcl.DistanceResult()))
    return best


def finger_height(q=Q0, links=("gripper_link",)) -> float:
    """The lowest point of the shapes of ``links`` above the mount at ``q`` (metres): box corners, cylinder rims."""
    low = np.inf
    for link, frame in link_frames(q, np.eye(4)).items():
        if link not in links:
            continue
        for c in urdf().link_map[link].collisions:
            F = frame @ (np.eye(4) if c.origin is None else np.asarray(c.origin, float))
            g = c.geometry
            if g.box is not None:
                h = 0.5 * np.asarray(g.box.size, float)
                corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
                z = float((corners @ F[:3, :3].T + F[:3, 3])[:, 2].min())
            else:
                r, length, az = float(g.cylinder.radius), float(g.cylinder.length), F[2, 2]
                z = float(F[2, 3] - (0.5 * length * abs(az) + r * np.sqrt(max(0.0, 1 - az * az))))
            low = min(low, z)
    return low


# ------------------------------------------------------------------ scenarios

def scenario(tmp_path, name, boxes, segments, mount_z, step=STEP) -> pathlib.Path:
    if not (tmp_path / "ur5.urdf").exists():
        shutil.copy(UR5, tmp_path / "ur5.urdf")
    box_text = ", ".join(f"{{min = {list(map(float, lo))}, max = {list(map(float, hi))}}}" for lo, hi in boxes)
    seg_text = "".join(f'\n[[motion.segment]]\nname = "s{i}"\njoints = {[list(map(float, q)) for q in w]}\n'
                       for i, w in enumerate(segments))
    f = tmp_path / f"{name}.toml"
    f.write_text(f"""name = "{name}"
[environment]
boxes = [{box_text}]
bounds = {{min = [0.0, 0.0, 0.0], size = 1.6}}
resolution = {MAX}
[robot]
urdf = "ur5.urdf"
mount = {{ translate = [{MOUNT_XY[0]}, {MOUNT_XY[1]}, {mount_z!r}], rotate = [0, 0, 0] }}
ignore_links = ["base_link"]
[motion]
step = {step}
{seg_text}""")
    return f


def floor(top: float) -> tuple[tuple, tuple]:
    (x0, y0), (x1, y1) = FLOOR_XY
    return (x0, y0, 0.3), (x1, y1, top)


def check(path, segments, base_z, *, backends=("explicit",), base=4, expect=None):
    """Run the loop on every backend, compare with the oracle; returns (outcomes, oracle distance)."""
    outs = {}
    for b in backends:
        require_backend(b)
        outs[b] = verify(path, base=base, max_res=MAX, backend=b)
    from workflow import problem_for
    grid = problem_for(path, MAX).grid
    oracle = Oracle(grid, mount(base_z))
    d, link, q = oracle.sweep(segments)
    verdicts = {b: o.verdict for b, o in outs.items()}
    assert len(set(verdicts.values())) == 1, f"backends disagree: {verdicts}"
    for b, o in outs.items():
        if d <= 0:
            assert o.verdict is not Verdict.SAFE, f"{b}: SAFE, but {link} meets a SOLID voxel at q = {q.tolist()}"
        if o.verdict is Verdict.UNSAFE:
            assert d <= 1e-6, f"{b}: UNSAFE, but the oracle keeps {d:.6f} m from every SOLID voxel (closest: {link})"
            c = o.contact
            assert c is not None and c.part in LINKS and c.config is not None, c
            dist = link_voxel_distance(c.config, mount(base_z), c.part, c.voxel, grid.translate, grid.voxel_size)
            assert dist <= 1e-6, (f"{b}: reported contact of {c.part} with voxel {c.voxel} at q = "
                                  f"{np.asarray(c.config).tolist()}: fcl says they are {dist:.3g} m apart")
        if expect is not None:
            assert o.verdict in expect, f"{b}: {o.verdict} (oracle: {d:.5f} m, {link}); expected {expect}"
    return outs, d


def _mount_for(finger_gap: float) -> float:
    """Mount height that puts the fingertips at Q0 ``finger_gap`` metres above z = 0.5 (a voxel face)."""
    return 0.5 + finger_gap - finger_height()


# ------------------------------------------------------------------ the tests

def test_the_oracle_agrees_with_itself():
    """yourdfpy's frames put the fingertips where the UR5's published kinematics does (pointing down at Q0),
    and pan keeps every height (the near miss relies on it)."""
    h0, h1 = finger_height(Q0), finger_height(Q1)
    assert abs(h0 - h1) < 1e-9 and 0.3 < h0 < 0.35, (h0, h1)
    # the wrists stay over 5 cm above the fingertips
    assert finger_height(Q0, ("wrist_1_link", "wrist_2_link", "wrist_3_link")) > h0 + 0.05
    frames = link_frames(Q0, np.eye(4))
    assert frames["gripper_link"][2, 2] < -0.999999   # the gripper's z points down


SLOW = pytest.mark.slow


@pytest.mark.parametrize("backends", [("explicit",), pytest.param(("explicit", "bmc", "nusmv"), marks=SLOW)])
def test_clear_motion_is_safe(tmp_path, backends):
    segs = [[Q0, Q1], [Q1, Q2]]
    z = _mount_for(0.1)
    f = scenario(tmp_path, "clear", [((0.05, 0.05, 0.0), (0.3, 0.3, 0.25)), floor(0.3 + 0.04)], segs, z)
    outs, d = check(f, segs, z, backends=backends, expect={Verdict.SAFE})
    assert d > 0.05, d


def test_fingers_in_a_floor_are_unsafe(tmp_path):
    """The fingers go 1 cm into a floor under the whole pan motion: UNSAFE from the first pose."""
    segs = [[Q0, Q1]]
    z = _mount_for(-0.01)
    f = scenario(tmp_path, "floor", [floor(0.49)], segs, z)
    outs, d = check(f, segs, z, backends=("explicit", "bmc", "nusmv"), expect={Verdict.UNSAFE})
    assert d <= 0
    for o in outs.values():
        assert o.contact.part == "gripper_link", o.contact


@pytest.mark.slow   # about 30 s: the cover is refined some 200 times before the exact contact
def test_a_post_in_the_gripper_path_is_unsafe(tmp_path):
    """A thin post stands where the gripper passes at pan = 0.25: UNSAFE on the gripper (or the wrist) along
    the motion, not at its start."""
    z = _mount_for(0.1)
    grip = link_frames([0.25] + Q0[1:], mount(z))["gripper_link"][:3, 3]
    lo, hi = grip - [0.012, 0.012, 0.15], grip + [0.012, 0.012, 0.0]
    segs = [[Q0, Q1]]
    f = scenario(tmp_path, "post", [(tuple(lo), tuple(hi))], segs, z)
    outs, d = check(f, segs, z, backends=("explicit",), expect={Verdict.UNSAFE})  # bmc: about 5 min here
    for o in outs.values():
        c = o.contact
        assert c.part in ("gripper_link", "wrist_3_link") and 0.0 < c.config[0] < 0.25, (c.part, c.config)


@pytest.mark.slow
@pytest.mark.parametrize("gap", [0.004, 0.008])
def test_a_near_miss_is_never_unsafe(tmp_path, gap):
    """The fingertips pass ``gap`` above the floor's top voxel face (z = 0.5): SAFE or UNKNOWN, never UNSAFE."""
    segs = [[Q0, Q1]]
    z = _mount_for(gap)
    f = scenario(tmp_path, "near", [floor(0.49)], segs, z)
    outs, d = check(f, segs, z, backends=("explicit",), expect={Verdict.SAFE, Verdict.UNKNOWN})
    assert gap - 1e-6 < d < gap + 1e-6, (d, gap)


def test_a_sinking_sweep_finds_its_first_contact(monkeypatch):
    """One step on which the gripper sweeps sideways (pan) while it sinks into a floor 2 mm below the fingers:
    the contact search's margin stalls within the witness's convergence just before the contact, so it must
    step on by its resolution and show the contact (it once spent all its 512 evaluations there and showed
    none). The contact is checked with fcl at the configuration found, and no configuration before it, sampled,
    meets a voxel."""
    from types import SimpleNamespace

    from voxcegar.core.robot import body as body_mod
    from voxcegar.core.robot.urdf import load_arm
    z = _mount_for(0.002)
    arm = load_arm(UR5, mount_translate=(*MOUNT_XY, z), source="ur5.urdf")
    body = body_mod.ArmBody(arm, [body_mod.Part(n, n, arm.shapes_of(n)) for n in arm.links if n != "base_link"])
    occ = np.zeros((MAX,) * 3, dtype=bool)
    (x0, y0), (x1, y1) = FLOOR_XY
    occ[round(x0 / VS):round(x1 / VS), round(y0 / VS):round(y1 / VS), :round(0.5 / VS)] = True  # top z = 0.5
    ca = np.array(Q0)
    cb = ca + [0.06, 0.01, 0.0, 0.0, 0.0, 0.0]   # pan 0.06 rad while the shoulder lowers the fingers ~6 mm
    visits = []
    exact_at = body_mod.ArmBody.exact_at
    monkeypatch.setattr(body_mod.ArmBody, "exact_at", lambda self, *a, **k: visits.append(1) or exact_at(self, *a, **k))
    found = body.step_contact(ca, cb, 0.0, occ, np.zeros(3), VS)
    assert found is not None, f"no contact shown after {len(visits)} evaluations"
    assert len(visits) < body_mod.MAX_CONTACT_NODES
    t, hit = found
    name = body.parts[hit["part"]].name
    assert name == "gripper_link"
    q = ca + t * (cb - ca)
    assert link_voxel_distance(q, mount(z), name, hit["voxel"], np.zeros(3), VS) <= 1e-6
    oracle = Oracle(SimpleNamespace(voxel_size=VS, translate=np.zeros(3), occupancy=occ), mount(z))
    # the search's resolution: no point moves more than CONTACT_RESOLUTION metres in dt_res
    dt_res = body_mod.CONTACT_RESOLUTION / float((body.part_coeff @ np.abs(cb - ca)).max())
    for s in np.linspace(0.0, t - 4 * dt_res, 120):
        assert oracle.contact(ca + s * (cb - ca)) is None, f"fcl: contact at t = {s} before the one found ({t})"


def test_a_graze_below_the_tolerance_is_unknown_and_says_where_the_shape_is(tmp_path):
    """The fingertips pass 0.05 mm above the floor's top face (below the 0.1 mm motion tolerance): UNKNOWN, never
    SAFE or UNSAFE, and the reason gives the exact shape's distance there (the cover's bound is below it), which
    the oracle's own finger height confirms."""
    import re
    segs = [[Q0, Q1]]
    gap = 5e-5
    z = _mount_for(gap)
    f = scenario(tmp_path, "graze", [floor(0.49)], segs, z)
    outs, d = check(f, segs, z, backends=("explicit",), expect={Verdict.UNKNOWN})
    assert abs(d - gap) < 1e-6, d
    reason = outs["explicit"].reason
    m = re.search(r"'(\w+)' is ([0-9.e-]+) mm from Max-res voxel", reason)
    assert m is not None, reason
    assert m.group(1) == "gripper_link" and abs(float(m.group(2)) - gap * 1000) < 1e-3, reason
