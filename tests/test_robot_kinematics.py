"""Forward kinematics and the motion bound (core/robot/kinematics.py), joint-space waypoints (trajectory.py).

Expected values come from elsewhere: yourdfpy's own forward kinematics, the UR5's published DH parameters,
hand-computed small arms, and finely sampled motions (the bound must hold, and not be absurdly loose)."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import EXAMPLES, need
from voxcegar.core.errors import InputError
from voxcegar.core.robot.kinematics import coefficient_max, link_transforms, max_motion, motion_coefficients
from voxcegar.core.robot.trajectory import check_limits, count_joint_poses, read_joints_csv, sample_joint_path
from voxcegar.core.robot.urdf import hull_points, load_arm, pose_matrix

yourdfpy = need("yourdfpy")
need("trimesh")

OURS = EXAMPLES / "ur5_cell" / "ur5.urdf"

#: every joint type, rpy everywhere, a non-unit revolute axis, a fixed joint mid-chain, a branch
ZOO = """<?xml version="1.0"?>
<robot name="zoo">
  <link name="base"/>
  <link name="a"><collision><origin xyz="0.1 0 0.2" rpy="0.3 0.2 0.1"/><geometry><box size="0.1 0.2 0.3"/></geometry>
    </collision></link>
  <link name="b"/>
  <link name="c"><collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <link name="d"><collision><origin xyz="0 0.3 0"/><geometry><cylinder radius="0.04" length="0.2"/></geometry>
    </collision></link>
  <link name="side"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <joint name="j_rev" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.4 -0.5 0.6"/><axis xyz="0 1 1"/><limit lower="-2" upper="2.5"/></joint>
  <joint name="j_fix" type="fixed"><parent link="a"/><child link="b"/><origin xyz="0.3 0.1 -0.1" rpy="1 2 3"/></joint>
  <joint name="j_pri" type="prismatic"><parent link="b"/><child link="c"/>
    <origin xyz="0 0.2 0.1" rpy="-0.3 0.1 0.7"/><axis xyz="0.6 0 0.8"/><limit lower="-0.3" upper="0.5"/></joint>
  <joint name="j_con" type="continuous"><parent link="c"/><child link="d"/>
    <origin xyz="0.25 0 0" rpy="0 1.2 0"/><axis xyz="1 0 0"/></joint>
  <joint name="j_side" type="revolute"><parent link="a"/><child link="side"/>
    <origin xyz="0 0 0.4"/><axis xyz="1 0 0"/><limit lower="-1" upper="1"/></joint>
</robot>
"""


@pytest.fixture
def reference(shared_data) -> Path:
    return shared_data / "robots" / "example-robot-data" / "robots" / "ur_description" / "urdf" / "ur5_robot.urdf"


@pytest.fixture
def zoo(tmp_path) -> Path:
    f = tmp_path / "zoo.urdf"
    f.write_text(ZOO)
    return f


def configurations(arm, n: int, seed: int = 0) -> np.ndarray:
    lo = np.where(np.isfinite(arm.lower), arm.lower, -2 * np.pi)
    hi = np.where(np.isfinite(arm.upper), arm.upper, 2 * np.pi)
    return np.random.default_rng(seed).uniform(lo, hi, (n, arm.dof))


def against_yourdfpy(path: Path, arm) -> float:
    model = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    assert model.actuated_joint_names == arm.joints
    q = configurations(arm, 25, seed=1)
    fk = link_transforms(arm, q)
    err = 0.0
    for i in range(len(q)):
        model.update_cfg(q[i])
        for link in fk:
            err = max(err, float(np.abs(arm.mount @ model.get_transform(link) - fk[link][i]).max()))
    return err


# --- forward kinematics -----------------------------------------------------------------------------------------

def test_fk_matches_yourdfpy_on_the_reference_ur5(reference):
    arm = load_arm(reference, source="ur5_robot.urdf")
    assert against_yourdfpy(reference, arm) < 1e-12


def test_fk_matches_yourdfpy_on_every_joint_type_with_a_mount(zoo):
    arm = load_arm(zoo, mount_translate=(1, 2, 3), mount_rpy=(0.1, -0.2, 0.3), source="zoo.urdf")
    assert arm.kinds == ["revolute", "prismatic", "continuous", "revolute"]
    assert against_yourdfpy(zoo, arm) < 1e-12


def test_fk_hand_computed():
    """The UR5's first two frames by hand: the pan turns about z 0.089159 m up; the shoulder sits 0.13585 m
    along the turned y."""
    arm = load_arm(OURS, source="ur5.urdf")
    q = np.zeros((2, 6))
    q[1, 0] = np.pi / 2
    fk = link_transforms(arm, q)
    assert np.allclose(fk["shoulder_link"][0], pose_matrix((0, 0, 0.089159)), atol=1e-15)
    assert np.allclose(fk["shoulder_link"][1], pose_matrix((0, 0, 0.089159), (0, 0, np.pi / 2)), atol=1e-15)
    # upper arm: 0.13585 along the shoulder's y, turned by the pan: -0.13585 along world x
    assert np.allclose(fk["upper_arm_link"][1][:3, 3], [-0.13585, 0, 0.089159], atol=1e-15)


def dh_ur5(q: np.ndarray) -> np.ndarray:
    """(n, 6) -> (n, 4, 4): Universal Robots' published DH table, T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)."""
    a = [0, -0.425, -0.39225, 0, 0, 0]
    d = [0.089159, 0, 0, 0.10915, 0.09465, 0.0823]
    alpha = [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0]
    out = np.repeat(np.eye(4)[None], len(q), axis=0)
    for i in range(6):
        ct, st, ca, sa = np.cos(q[:, i]), np.sin(q[:, i]), np.cos(alpha[i]), np.sin(alpha[i])
        t = np.zeros((len(q), 4, 4))
        t[:, 0] = np.stack([ct, -st * ca, st * sa, a[i] * ct], axis=1)
        t[:, 1] = np.stack([st, ct * ca, -ct * sa, a[i] * st], axis=1)
        t[:, 2] = [0, sa, ca, d[i]]
        t[:, 3] = [0, 0, 0, 1]
        out = out @ t
    return out


@pytest.mark.parametrize("which", ["reference", "ours"])
def test_fk_matches_the_dh_parameters(request, which):
    """The DH base frame is the URDF's 'base' (base_link turned by pi about z), the DH end frame is 'tool0'."""
    path = OURS if which == "ours" else request.getfixturevalue("reference")
    arm = load_arm(path, source=path.name)
    q = configurations(arm, 200, seed=2)
    fk = link_transforms(arm, q)
    got = np.linalg.inv(fk["base"]) @ fk["tool0"]
    want = dh_ur5(q)
    assert np.abs(got[:, :3, 3] - want[:, :3, 3]).max() < 1e-9
    assert np.abs(got[:, :3, :3] - want[:, :3, :3]).max() < 1e-9  # the URDF's pi/2 has 12 digits


def test_our_ur5_matches_the_reference(reference):
    ours, ref = load_arm(OURS, source="ours"), load_arm(reference, source="ref")
    assert ours.joints == ref.joints
    assert np.array_equal(ours.lower, ref.lower) and np.array_equal(ours.upper, ref.upper)
    q = configurations(ours, 200, seed=3)
    a, b = link_transforms(ours, q), link_transforms(ref, q)
    shared = set(a) & set(b) - {"world"}
    assert shared >= {"base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link",
                      "wrist_2_link", "wrist_3_link", "ee_link", "tool0", "base"}
    assert max(np.abs(a[k] - b[k]).max() for k in shared) < 1e-12


def test_fk_is_fast_and_checks_its_input():
    arm = load_arm(OURS, source="ur5.urdf")
    q = configurations(arm, 2000)
    link_transforms(arm, q)
    t = time.perf_counter()
    for _ in range(5):
        fk = link_transforms(arm, q)
    per_call = (time.perf_counter() - t) / 5
    assert len(fk) == 11 and fk["tool0"].shape == (2000, 4, 4)
    assert per_call < 0.05, f"{per_call * 1e3:.1f} ms for 2,000 configurations"  # about 3 ms on 2 cores
    with pytest.raises(ValueError, match=r"q must be \(n, 6\)"):
        link_transforms(arm, np.zeros(6))


# --- the motion bound -----------------------------------------------------------------------------------------------

def path_lengths(arm, link: str, points: np.ndarray, qa: np.ndarray, qb: np.ndarray, sub: int = 2000):
    """(k,) metres: the points' paths on the straight step qa -> qb, summed over ``sub`` sub-steps."""
    qs = qa + np.linspace(0.0, 1.0, sub + 1)[:, None] * (qb - qa)
    t = link_transforms(arm, qs)[link]
    w = np.einsum("nij,kj->nki", t[:, :3, :3], points) + t[:, None, :3, 3]
    return np.linalg.norm(np.diff(w, axis=0), axis=2).sum(axis=0)


def link_points(arm, link: str) -> np.ndarray:
    return np.concatenate([hull_points(s) for s in arm.shapes_of(link)])


def test_bound_holds_and_is_not_loose_on_the_ur5():
    arm = load_arm(OURS, source="ur5.urdf")
    rng = np.random.default_rng(4)
    ratios = []
    for _ in range(12):
        qa = configurations(arm, 1, seed=int(rng.integers(1 << 30)))
        qb = qa + rng.uniform(-0.2, 0.2, (1, 6))
        for link in arm.links[1:]:  # the base does not move
            pts = link_points(arm, link)
            actual = path_lengths(arm, link, pts, qa, qb)
            bound = max_motion(arm, link, pts, qa, qb)[:, 0]
            assert np.all(actual <= bound + 1e-12), link
            ratios.append(bound.max() / actual.max())
    assert max(ratios) < 10 and np.median(ratios) < 4, (max(ratios), np.median(ratios))


def test_bound_holds_for_every_joint_type(zoo):
    arm = load_arm(zoo, source="zoo.urdf")
    rng = np.random.default_rng(5)
    for _ in range(10):
        qa = configurations(arm, 1, seed=int(rng.integers(1 << 30)))
        qb = np.clip(qa + rng.uniform(-0.4, 0.4, (1, 4)), arm.lower, arm.upper)
        for link in arm.links:
            pts = np.concatenate([link_points(arm, link), rng.uniform(-0.5, 0.5, (20, 3))])
            assert np.all(path_lengths(arm, link, pts, qa, qb) <= max_motion(arm, link, pts, qa, qb)[:, 0] + 1e-12)


def test_the_last_joint_of_a_chain_is_exact():
    """Turning only the link's own joint by t moves a point along an arc of radius dist(point, axis): the bound
    is that arc (distance to the axis from the world frames, not from the coefficient code)."""
    arm = load_arm(OURS, source="ur5.urdf")
    q = configurations(arm, 1, seed=6)
    fk = link_transforms(arm, q)
    for j in (j for j in arm.tree if j.index >= 0):
        pts = link_points(arm, j.child)
        frame = fk[j.child][0]
        axis = frame[:3, :3] @ j.axis
        world = pts @ frame[:3, :3].T + frame[:3, 3]
        rel = world - frame[:3, 3]
        dist = np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1)
        assert np.allclose(motion_coefficients(arm, j.child, pts)[:, j.index], dist, atol=1e-12)


def test_coefficients_hand_computed(tmp_path):
    """base -(revolute about x)-> a -(prismatic along z at (0, 0.2, 0), [-0.2, 0.5])-> b -(revolute about z at
    (0.3, 0, 0))-> c, point (0.1, 0, 0) in c: 0.1 for the last joint, 1 for the slide, and for the first
    0.2 (the slide's origin from the x axis) + 0.5 (its travel) + 0.3 + 0.1 = 1.1."""
    f = tmp_path / "h.urdf"
    f.write_text('<robot name="h"><link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="e"/>'
                 '<joint name="r0" type="revolute"><parent link="base"/><child link="a"/><axis xyz="1 0 0"/>'
                 '<limit lower="-1" upper="1"/></joint>'
                 '<joint name="p" type="prismatic"><parent link="a"/><child link="b"/><origin xyz="0 0.2 0"/>'
                 '<axis xyz="0 0 1"/><limit lower="-0.2" upper="0.5"/></joint>'
                 '<joint name="r2" type="continuous"><parent link="b"/><child link="c"/><origin xyz="0.3 0 0"/>'
                 '<axis xyz="0 0 1"/></joint>'
                 '<joint name="off" type="revolute"><parent link="base"/><child link="e"/><axis xyz="0 0 1"/>'
                 '<limit lower="-1" upper="1"/></joint></robot>')
    arm = load_arm(f, source="h.urdf")
    c = motion_coefficients(arm, "c", np.array([[0.1, 0, 0], [0, 0, 0.2]]))
    assert np.allclose(c, [[1.1, 1, 0.1, 0], [0.2 + 0.5 + 0.3 + 0.2, 1, 0, 0]], atol=1e-15)
    assert np.allclose(motion_coefficients(arm, "base", np.ones((1, 3))), 0)
    dq = np.array([[0.1, -0.2, 0.3, 5.0]])
    assert np.allclose(max_motion(arm, "c", np.array([[0.1, 0, 0]]), np.zeros((1, 4)), dq), 0.11 + 0.2 + 0.03)
    with pytest.raises(ValueError, match="no link 'zz'"):
        motion_coefficients(arm, "zz", np.zeros((1, 3)))


def test_coefficient_max_bounds_every_collision_point():
    arm = load_arm(OURS, source="ur5.urdf")
    cmax = coefficient_max(arm)
    rng = np.random.default_rng(7)
    for s in arm.shapes:
        hull = hull_points(s)
        pts = rng.dirichlet(np.ones(len(hull)), 50) @ hull  # points of the hull
        assert np.all(motion_coefficients(arm, s.link, pts) <= cmax + 1e-12)
    assert cmax[0] > cmax[-1] > 0  # the base turns everything, the last wrist only the flange and gripper


# --- joint-space waypoints ------------------------------------------------------------------------------------------

def test_sampling_hand_computed():
    w = np.array([[0.0, 0.0], [0.1, 0.05], [0.1, 0.05], [0.1, 0.05 + 1e-3]])
    cmax = np.array([1.0, 2.0])
    # edge 0: bound 0.1 + 0.1 = 0.2 -> 4 parts; edge 1: none (repeated); edge 2: 0.002 -> 1 part
    p = sample_joint_path(w, cmax, 0.05)
    assert count_joint_poses(w, cmax, 0.05) == len(p) == 6
    assert np.allclose(p[:5], np.linspace(w[0], w[1], 5)) and np.array_equal(p[-1], w[-1])
    assert count_joint_poses(w, cmax, 1e-300) == 2**62  # no overflow, no allocation


def test_sampled_ur5_poses_are_at_most_a_step_apart():
    """Consecutive poses: every collision point moves (chord, from FK) at most ``step``."""
    arm = load_arm(OURS, source="ur5.urdf")
    w = np.array([[0, -1.5, 1.2, -1.2, -1.6, 0], [1.0, -1.0, 0.8, -1.5, -1.6, 0.5], [1.0, -1.0, 0.8, -1.5, -1.6, 0.5],
                  [-0.5, -2.0, 2.0, 0.0, 0.0, 3.0]])
    step = 0.02
    p = sample_joint_path(w, coefficient_max(arm), step)
    assert len(p) == count_joint_poses(w, coefficient_max(arm), step) > 3
    assert all(any(np.array_equal(r, x) for r in p) for x in w)
    fk = link_transforms(arm, p)
    worst = 0.0
    for link in arm.links:
        pts = link_points(arm, link)
        world = np.einsum("nij,kj->nki", fk[link][:, :3, :3], pts) + fk[link][:, None, :3, 3]
        worst = max(worst, float(np.linalg.norm(np.diff(world, axis=0), axis=2).max()))
    assert 0.2 * step < worst <= step


def test_read_joints_csv_any_order_and_time(tmp_path):
    f = tmp_path / "j.csv"
    f.write_text("time_from_start, b ,a\n0, 2, 1\n\n0.5,4.5,-3e-1\n")
    assert read_joints_csv(f, ["a", "b"], "j.csv").tolist() == [[1, 2], [-0.3, 4.5]]


@pytest.mark.parametrize("text,match", [
    ("", "empty joints CSV"),
    ("a,b,c\n1,2,3\n", "row 1, column 3: 'c' is not a joint of the arm"),
    ("a,a,b\n1,2,3\n", "row 1, column 2: 'a' appears twice"),
    ("t,time,a,b\n0,0,1,2\n", "more than one time column"),
    ("a\n1\n", "no column for joint(s) b"),
    ("a,b\n", "no waypoint after the header"),
    ("a,b\n1,2\n1,2,3\n", "row 3: 3 fields, the header has 2"),
    ("a,b\n1,2\n\n3,x\n", "row 4, column 'b': 'x' is not a finite number"),
    ("a,b\n1,nan\n", "row 2, column 'b': 'nan' is not a finite number"),
])
def test_read_joints_csv_errors(tmp_path, text, match):
    f = tmp_path / "j.csv"
    f.write_text(text)
    with pytest.raises(InputError, match=re.escape(match)) as e:
        read_joints_csv(f, ["a", "b"], "cell/j.csv")
    assert str(e.value).startswith("cell/j.csv: ") and "\n" not in str(e.value)


def test_check_limits():
    arm = load_arm(OURS, source="ur5.urdf")
    ok = np.array([[0, 0, np.pi + 1e-13, 0, 0, 0], [2 * np.pi] * 2 + [0] * 4])
    check_limits(arm, ok, "motion.segment[0].joints", "cell.toml")
    bad = np.array([[0.0] * 6, [0, 0, 3.2, 0, 0, 0]])
    with pytest.raises(InputError) as e:
        check_limits(arm, bad, "motion.segment[0].joints", "cell.toml")
    msg = str(e.value)
    assert msg.startswith("cell.toml: motion.segment[0].joints[1]: joint 'elbow_joint' = 3.2 is outside its limits")
    assert "[-3.14159265359, 3.14159265359]" in msg
    with pytest.raises(InputError, match="needs 6 joint values"):
        check_limits(arm, np.zeros((2, 5)), "k", "cell.toml")
