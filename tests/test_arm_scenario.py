"""Arm scenarios ([robot] urdf = ...): bad input is one line and exit code 3; joints_csv and cuRobo spheres work.

Every scenario is written into tmp_path beside a copy of the example UR5 (it has no meshes), so every path in it
is relative to the scenario file.
"""

from __future__ import annotations

import json
import pathlib
import shutil

import numpy as np
import pytest

from conftest import cli
from voxcegar.core.loop import problem_from
from voxcegar.core.scenario import load_scenario

UR5 = pathlib.Path(__file__).resolve().parents[1] / "examples" / "ur5_cell" / "ur5.urdf"
JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
          "wrist_3_joint"]
Q0 = [0.0, -1.2, 1.2, -1.5708, -1.5708, 0.0]
Q1 = [0.5, -1.2, 1.2, -1.5708, -1.5708, 0.0]
Q2 = [0.5, -1.0, 1.4, -1.9, -1.5708, 0.3]

ENV = """
name = "arm input"
[environment]
boxes = [{min = [0.1, 0.1, 0.0], max = [0.3, 0.3, 0.2], name = "crate"}]
bounds = {min = [0.0, 0.0, 0.0], size = 1.6}
resolution = 16
"""
ROBOT = """
[robot]
urdf = "ur5.urdf"
mount = { translate = [0.8, 0.8, 0.2], rotate = [0, 0, 0] }
ignore_links = ["base_link"]
"""
MOTION = f"""
[motion]
step = 0.02
[[motion.segment]]
name = "s"
joints = [{Q0}, {Q1}]
[[motion.segment]]
name = "t"
joints = [{Q1}, {Q2}]
"""


def scene(tmp_path, robot=ROBOT, motion=MOTION, env=ENV, name="arm.toml") -> pathlib.Path:
    if not (tmp_path / "ur5.urdf").exists():
        shutil.copy(UR5, tmp_path / "ur5.urdf")
    f = tmp_path / name
    f.write_text(env + robot + motion)
    return f


def one_line_error(p) -> str:
    assert "Traceback" not in p.stderr, p.stderr
    lines = [ln for ln in p.stderr.strip().splitlines() if not ln.startswith("voxcegar: warning")]
    assert len(lines) == 1, p.stderr
    return lines[0]


def input_error(f) -> str:
    p = cli("verify", f, "--base", 2, "--quiet")
    assert p.returncode == 3, (p.returncode, p.stdout, p.stderr)
    line = one_line_error(p)
    assert f.name in line, line
    return line


def test_the_base_scenario_is_fine(tmp_path):
    p = cli("verify", scene(tmp_path), "--base", 2, "--quiet")
    assert p.returncode == 0, p.stderr


# ------------------------------------------------------------------ bad input

def test_waypoint_outside_the_joint_limits_names_the_joint(tmp_path):
    bad = [0.0, -1.2, 3.3, -1.5708, -1.5708, 0.0]   # elbow_joint is limited to +-pi
    line = input_error(scene(tmp_path, motion=MOTION.replace(str(Q2), str(bad))))
    assert "elbow_joint" in line and "3.3" in line and "motion.segment[1].joints[1]" in line, line


def test_waypoint_of_the_wrong_length(tmp_path):
    line = input_error(scene(tmp_path, motion=MOTION.replace(str(Q1) + "]\n[[", str(Q1[:5]) + "]\n[[")))
    assert "motion.segment[0].joints[1]" in line and "6" in line, line
    line = input_error(scene(tmp_path, motion=MOTION.replace(str(Q2), str(Q2 + [0.0]))))
    assert "motion.segment[1].joints[1]" in line and "6" in line, line


def test_joints_and_joints_csv_together(tmp_path):
    (tmp_path / "s.csv").write_text(",".join(JOINTS) + "\n" + ",".join(map(str, Q0)) + "\n"
                                    + ",".join(map(str, Q1)) + "\n")
    motion = MOTION.replace(f"joints = [{Q0}, {Q1}]", f'joints = [{Q0}, {Q1}]\njoints_csv = "s.csv"')
    line = input_error(scene(tmp_path, motion=motion))
    assert "motion.segment[0]" in line and "joints_csv" in line, line


def test_a_segment_with_neither_joints_nor_csv(tmp_path):
    line = input_error(scene(tmp_path, motion=MOTION.replace(f"joints = [{Q0}, {Q1}]", "")))
    assert "motion.segment[0]" in line, line


def test_missing_urdf_file(tmp_path):
    line = input_error(scene(tmp_path, robot=ROBOT.replace('"ur5.urdf"', '"no_such.urdf"')))
    assert "robot.urdf" in line and "no_such.urdf" in line, line


def test_unknown_key_in_robot(tmp_path):
    line = input_error(scene(tmp_path, robot=ROBOT + 'colour = "red"\n'))
    assert "robot.colour" in line, line


def test_unknown_ignored_link(tmp_path):
    p = cli("verify", scene(tmp_path, robot=ROBOT.replace('["base_link"]', '["base_lnk"]')), "--base", 2)
    assert p.returncode == 3
    line = one_line_error(p)
    # named after the URDF (ur5.urdf: ignore_links: ...), though the mistake is in the scenario's robot table
    assert "ignore_links" in line and "base_lnk" in line, line


@pytest.mark.parametrize("extra,key", [
    ("padding = -0.1", "robot.padding"),
    ("cover_radius = 0", "robot.cover_radius"),
    ('tool = "nope"', "robot.tool"),
    ('clearance = "a"', "robot.clearance"),
    ('packages = {x = "nowhere"}', "robot.packages.x"),
    ('mount = { translate = [0.8, 0.8], rotate = [0, 0, 0] }', "robot.mount.translate"),
    ('attach = [{link = "gripper_link", segments = ["s"]}]', "robot.attach[0]"),
    ('attach = [{link = "gripper_link", segments = ["s"], boxes = [{min = [0, 0, 0], max = [0, 0.1, 0.1]}]}]',
     "robot.attach[0].boxes[0].max"),
    ('attach = [{link = "gripper_link", segments = ["s"], spheres = [{center = [0, 0, 0], radius = 0}]}]',
     "robot.attach[0].spheres[0].radius"),
    ('attach = [{link = "gripper_link", segments = "s", spheres = [{center = [0, 0, 0], radius = 0.1}]}]',
     "robot.attach[0].segments"),
])
def test_other_bad_robot_values(tmp_path, extra, key):
    robot = ROBOT.replace('mount = { translate = [0.8, 0.8, 0.2], rotate = [0, 0, 0] }\n', "") \
        if extra.startswith("mount") else ROBOT
    line = input_error(scene(tmp_path, robot=robot + extra + "\n"))
    assert key in line, line


def test_a_cover_radius_too_small_is_an_input_error(tmp_path):
    """Over 100000 cells for a shape: exit 3 naming robot.cover_radius (it was an internal error, exit 6)."""
    line = input_error(scene(tmp_path, robot=ROBOT + "cover_radius = 1e-7\n"))
    assert "robot.cover_radius" in line, line


ATTACH = """
[[robot.attach]]
link = "{link}"
segments = {segments}
boxes = [{{min = [-0.02, -0.02, 0.0], max = [0.02, 0.02, 0.1]}}]
"""


def test_attach_to_a_link_that_does_not_exist(tmp_path):
    line = input_error(scene(tmp_path, robot=ROBOT + ATTACH.format(link="gripper_lnk", segments='["t"]')))
    assert "robot.attach[0].link" in line and "gripper_lnk" in line, line


def test_attach_on_a_segment_that_does_not_exist(tmp_path):
    line = input_error(scene(tmp_path, robot=ROBOT + ATTACH.format(link="gripper_link", segments='["t", "u"]')))
    assert "robot.attach[0].segments[1]" in line and "u" in line, line


def test_attach_that_is_fine_loads(tmp_path):
    sc = load_scenario(scene(tmp_path, robot=ROBOT + ATTACH.format(link="gripper_link", segments='["t"]')))
    payload = [p for p in sc.arm.parts if p.segments is not None]
    assert len(payload) == 1 and payload[0].segments == frozenset({"t"}) and payload[0].link == "gripper_link"


@pytest.mark.parametrize("text,key", [
    ("collision_spheres: {gripper_link: [{center: [0, 0, 0.05], radius: 0.04}]\n", None),        # YAML syntax
    ("collision_spheres: [1, 2, 3]\n", None),                                                      # not a mapping
    ("collision_spheres: {gripper_lnk: [{center: [0, 0, 0.05], radius: 0.04}]}\n", "gripper_lnk"),  # no such link
    ("collision_spheres: {gripper_link: [{center: [0, 0], radius: 0.04}]}\n", "center"),
    ("collision_spheres: {gripper_link: [{center: [0, 0, 0.05]}]}\n", "radius"),
    ("collision_spheres: {gripper_link: [{center: [0, 0, 0.05], radius: 0.04, colour: red}]}\n", "colour"),
    ("collision_spheres: {gripper_link: [{center: [0, 0, 0.05], radius: big}]}\n", "radius"),
    ("", None),                                                                                    # empty file
])
def test_bad_spheres_yaml(tmp_path, text, key):
    (tmp_path / "spheres.yml").write_text(text)
    line = input_error(scene(tmp_path, robot=ROBOT + 'spheres = "spheres.yml"\n'))
    assert "robot.spheres" in line, line
    if key:
        assert key in line, line


def test_missing_spheres_yaml(tmp_path):
    line = input_error(scene(tmp_path, robot=ROBOT + 'spheres = "nothing.yml"\n'))
    assert "robot.spheres" in line and "nothing.yml" in line, line


@pytest.mark.parametrize("csv,what", [
    ("time," + ",".join(JOINTS[:5]) + "\n0," + ",".join(map(str, Q0[:5])) + "\n", "wrist_3_joint"),   # no column
    ("time,elbow," + ",".join(JOINTS) + "\n", "elbow"),                                                # unknown
    (",".join(JOINTS) + "\n" + ",".join(map(str, Q0)) + "\n", "waypoint"),                           # one row
    (",".join(JOINTS) + "\n" + ",".join(map(str, Q0)) + "\n0,0,x,0,0,0\n", "elbow_joint"),             # not a number
    (",".join(JOINTS) + "\n" + ",".join(map(str, Q0)) + "\n0,0,4.0,0,0,0\n", "elbow_joint"),           # limits
])
def test_bad_joints_csv(tmp_path, csv, what):
    (tmp_path / "s.csv").write_text(csv)
    p = cli("verify", scene(tmp_path, motion=MOTION.replace(f"joints = [{Q0}, {Q1}]", 'joints_csv = "s.csv"')),
            "--base", 2)
    assert p.returncode == 3
    line = one_line_error(p)
    assert what in line and ("s.csv" in line or "arm.toml" in line), line


# ------------------------------------------------------------------ joints_csv

def _csv(rows, order, time=True) -> str:
    head = (["time_from_start"] if time else []) + [JOINTS[i] for i in order]
    lines = [",".join(head)]
    for k, q in enumerate(rows):
        lines.append(",".join(([f"{0.5 * k:g}"] if time else []) + [repr(float(q[i])) for i in order]))
    return "\n".join(lines) + "\n"


def test_joints_csv_in_another_order_gives_the_inline_poses(tmp_path):
    order = [3, 0, 5, 2, 1, 4]
    (tmp_path / "s.csv").write_text(_csv([Q0, Q1], order))
    (tmp_path / "t.csv").write_text(_csv([Q1, [0.3, -1.1, 1.3, -1.7, -1.5708, 0.1], Q2], order[::-1], time=False))
    inline = MOTION.replace(f"joints = [{Q1}, {Q2}]", f"joints = [{Q1}, [0.3, -1.1, 1.3, -1.7, -1.5708, 0.1], {Q2}]")
    via_csv = MOTION.replace(f"joints = [{Q0}, {Q1}]", 'joints_csv = "s.csv"').replace(
        f"joints = [{Q1}, {Q2}]", 'joints_csv = "t.csv"')
    a = scene(tmp_path, motion=inline, name="inline.toml")
    b = scene(tmp_path, motion=via_csv, name="csv.toml")
    sa, sb = load_scenario(a), load_scenario(b)
    for x, y in zip(sa.segments, sb.segments, strict=True):
        assert x.name == y.name and np.array_equal(np.asarray(x.waypoints), np.asarray(y.waypoints)), x.name
    pa = problem_from(sa, 16, source=str(a))
    pb = problem_from(sb, 16, source=str(b))
    assert np.array_equal(pa.graph.configs, pb.graph.configs)
    assert np.array_equal(pa.body.centres(pa.graph.configs), pb.body.centres(pb.graph.configs))
    ra = cli("verify", a, "--base", 2, "--format", "json")
    rb = cli("verify", b, "--base", 2, "--format", "json")
    assert ra.returncode == rb.returncode == 0, (ra.stderr, rb.stderr)
    ja, jb = json.loads(ra.stdout), json.loads(rb.stdout)
    assert ja["verdict"] == jb["verdict"] == "safe" and ja["poses"] == jb["poses"]


# ------------------------------------------------------------------ cuRobo spheres

def test_curobo_spheres_replace_the_urdf_shapes(tmp_path):
    (tmp_path / "spheres.yml").write_text(
        "robot: ur5\ncollision_spheres:\n"
        "  gripper_link:\n    - {center: [0.0, 0.0, 0.05], radius: 0.04}\n    - {center: [0.0, 0.0, 0.0], radius: -1}\n"
        "  forearm_link:\n    - center: [0.0, 0.0, 0.1]\n      radius: 0.06\n    - center: [0.0, 0.0, 0.3]\n"
        "      radius: 0.055\n"
        "  base_link:\n    - {center: [0.0, 0.0, 0.0], radius: 0.1}\n")
    sc = load_scenario(scene(tmp_path, robot=ROBOT + 'spheres = "spheres.yml"\n'))
    body = sc.arm
    assert body.given_spheres
    # only the links of the YAML, base_link ignored, the negative-radius slot left out
    assert sorted(p.link for p in body.parts) == ["forearm_link", "gripper_link"]
    by = {p.link: p for p in body.parts}
    assert [s.kind for s in by["gripper_link"].shapes] == ["sphere"]
    assert np.allclose(by["forearm_link"].centres, [[0, 0, 0.1], [0, 0, 0.3]])
    assert np.allclose(by["forearm_link"].radii, [0.06, 0.055])
    assert np.allclose(by["gripper_link"].centres, [[0, 0, 0.05]]) and np.allclose(by["gripper_link"].radii, [0.04])
    assert body.n_spheres == 3


# a block beside the arm's path (y < 0.4; the arm stays at y > 0.7) that the UR5's own shapes miss by far but a
# big given sphere on the gripper reaches
BLOCK_ENV = ENV.replace('[{min = [0.1, 0.1, 0.0], max = [0.3, 0.3, 0.2], name = "crate"}]',
                        '[{min = [1.2, 0.0, 0.0], max = [1.6, 0.4, 1.6], name = "wall"}]')


def _least_y(tmp_path) -> tuple[float, float]:
    """(least world y of every link's shapes, of the gripper link's origin) over the motion, from our own FK."""
    from voxcegar.core.robot.kinematics import link_transforms
    from voxcegar.core.robot.urdf import hull_points
    arm = load_scenario(scene(tmp_path, env=BLOCK_ENV, name="probe.toml")).arm.arm
    t = np.linspace(0, 1, 200)[:, None]
    q = np.concatenate([np.array(Q0) + t * np.subtract(Q1, Q0), np.array(Q1) + t * np.subtract(Q2, Q1)])
    frames = link_transforms(arm, q)
    shapes = min(float((np.einsum("nij,kj->nki", frames[link][:, :3, :3],
                                  np.concatenate([hull_points(s) for s in arm.shapes_of(link)]))
                        + frames[link][:, None, :3, 3])[..., 1].min()) for link in arm.links)
    return shapes, float(frames["gripper_link"][:, 1, 3].min())


def test_curobo_spheres_decide_the_verdict(tmp_path):
    """A big given sphere on the gripper reaches a wall the URDF shapes do not: UNSAFE on gripper_link with the
    spheres, SAFE with the shapes."""
    shapes_y, origin_y = _least_y(tmp_path)
    assert shapes_y - 0.5 > 0.2, shapes_y   # SOLID voxels (0.1 m at resolution 16) end at y = 0.5
    r = origin_y - 0.4 + 0.05               # reaches 5 cm into the wall itself
    (tmp_path / "big.yml").write_text(f"collision_spheres:\n  gripper_link:\n    - {{center: [0, 0, 0], radius: {r}}}\n")
    plain = scene(tmp_path, env=BLOCK_ENV, name="plain.toml")
    big = scene(tmp_path, env=BLOCK_ENV, robot=ROBOT + 'spheres = "big.yml"\n', name="big.toml")
    p = cli("verify", plain, "--base", 2, "--quiet")
    assert p.returncode == 0, p.stderr
    p = cli("verify", big, "--base", 2, "--format", "json")
    assert p.returncode == 1, p.stderr
    cex = json.loads(p.stdout)["counterexample"]
    assert cex["contact"]["link"] == "gripper_link", cex["contact"]
