"""Loading URDF arms (core/robot/urdf.py): the shared ros-industrial UR5, our example UR5, and small URDFs written
here for mesh lookup (package://, file://, relative) and for every refused input."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from conftest import EXAMPLES, need
from voxcegar.core.errors import InputError
from voxcegar.core.robot.urdf import ArmError, hull_points, load_arm, pose_matrix, rpy_matrix

trimesh = need("trimesh")
need("yourdfpy")

OURS = EXAMPLES / "ur5_cell" / "ur5.urdf"
UR5_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint"]
UR5_LINKS = ["base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
             "wrist_3_link"]


@pytest.fixture
def ur_description(shared_data) -> Path:
    return shared_data / "robots" / "example-robot-data" / "robots" / "ur_description"


def urdf_text(links: str, joints: str = "", name: str = "t") -> str:
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n{links}\n{joints}\n</robot>\n'


def revolute(name: str, parent: str, child: str, extra: str = "") -> str:
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>{extra}</joint>')


def mesh_arm(tmp_path: Path, uri: str, *, visual: str = "") -> Path:
    """A one-joint arm whose link 'b' has the collision mesh ``uri`` (and optionally a visual mesh)."""
    vis = f'<visual><geometry><mesh filename="{visual}"/></geometry></visual>' if visual else ""
    f = tmp_path / "robot" / "urdf" / "arm.urdf"
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(urdf_text(f'<link name="a"/><link name="b">{vis}<collision><geometry>'
                           f'<mesh filename="{uri}" scale="2 2 2"/></geometry></collision></link>',
                           revolute("j", "a", "b")))
    return f


def write_box_stl(path: Path) -> np.ndarray:
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=(0.1, 0.2, 0.3)).export(path)
    return np.array([[-0.05, -0.1, -0.15], [0.05, 0.1, 0.15]])


# --- the real files -----------------------------------------------------------------------------------------------

def test_reference_ur5_loads_without_its_visual_meshes(ur_description):
    f = ur_description / "urdf" / "ur5_robot.urdf"
    assert not (ur_description / "meshes" / "ur5" / "visual").exists()  # the URDF names them; they are absent
    arm = load_arm(f, source="ur5_robot.urdf")
    assert arm.name == "ur5" and arm.base_link == "world" and arm.source == "ur5_robot.urdf"
    assert arm.joints == UR5_JOINTS and arm.kinds == ["revolute"] * 6
    assert arm.lower.tolist() == [-6.28318530718] * 2 + [-3.14159265359] + [-6.28318530718] * 3
    assert arm.upper.tolist() == [6.28318530718] * 2 + [3.14159265359] + [6.28318530718] * 3
    assert arm.links == UR5_LINKS + ["ee_link"]
    assert [s.kind for s in arm.shapes] == ["mesh"] * 7 + ["box"]
    box = arm.shapes[-1]
    assert box.size == (0.01, 0.01, 0.01) and box.origin[:3, 3].tolist() == [-0.01, 0.0, 0.0]
    # each mesh is the STL as trimesh reads it (package://example-robot-data/... found above the URDF)
    for s, stl in zip(arm.shapes, ["base", "shoulder", "upperarm", "forearm", "wrist1", "wrist2", "wrist3"],
                      strict=False):
        m = trimesh.load(ur_description / "meshes" / "ur5" / "collision" / f"{stl}.stl", force="mesh")
        assert np.array_equal(s.vertices, m.vertices) and np.array_equal(s.faces, m.faces)


def test_our_ur5_is_primitives_with_a_gripper():
    arm = load_arm(OURS, source="ur5.urdf")
    assert arm.name == "ur5" and arm.base_link == "base_link" and arm.joints == UR5_JOINTS
    assert arm.links == UR5_LINKS + ["gripper_link"]
    assert {s.kind for s in arm.shapes} == {"cylinder", "box"}
    grip = arm.shapes_of("gripper_link")
    assert [s.size for s in grip] == [(0.08, 0.08, 0.02), (0.01, 0.02, 0.06), (0.01, 0.02, 0.06)]
    assert np.allclose(arm.lower, [-2 * np.pi] * 2 + [-np.pi] + [-2 * np.pi] * 3, atol=1e-10)


def inside_distance(p: np.ndarray, s) -> np.ndarray:
    """(k,) metres each link-frame point lies outside the primitive shape s (0 inside)."""
    inv = np.linalg.inv(s.origin)
    loc = p @ inv[:3, :3].T + inv[:3, 3]
    if s.kind == "cylinder":
        r, length = s.size
        return np.maximum(np.hypot(loc[:, 0], loc[:, 1]) - r, np.abs(loc[:, 2]) - length / 2).clip(0)
    return (np.abs(loc) - np.asarray(s.size) / 2).max(axis=1).clip(0)


def test_our_shapes_contain_the_reference_collision_meshes(ur_description):
    """Every vertex of the ros-industrial collision meshes is inside our cylinders (the same link frames)."""
    ref = load_arm(ur_description / "urdf" / "ur5_robot.urdf", source="ref")
    ours = load_arm(OURS, source="ours")
    for link in UR5_LINKS:
        (mesh,) = ref.shapes_of(link)
        v = hull_points(mesh)
        out = np.min([inside_distance(v, s) for s in ours.shapes_of(link)], axis=0)
        assert out.max() < 1e-3, (link, out.max())


def test_hull_points_of_primitives():
    from voxcegar.core.robot.urdf import Shape
    box = Shape("box", "l", pose_matrix((1, 0, 0)), (0.2, 0.4, 0.6))
    assert np.allclose(np.sort(hull_points(box), axis=0)[[0, -1]], [[0.9, -0.2, -0.3], [1.1, 0.2, 0.3]])
    cyl = Shape("cylinder", "l", pose_matrix(rpy=(np.pi / 2, 0, 0)), (0.1, 1.0))  # axis along -y
    assert np.allclose(np.abs(hull_points(cyl)).max(axis=0), [0.1, 0.5, 0.1])
    assert np.allclose(np.abs(hull_points(Shape("sphere", "l", np.eye(4), (0.3,)))), 0.3)


# --- conventions ----------------------------------------------------------------------------------------------------

def test_rpy_is_fixed_axes_x_y_z(tmp_path):
    """rpy = (90, 0, 90) degrees: Rz(90) Rx(90) sends x -> y, y -> z, z -> x (the moving-axes reading would send
    x -> z); the same convention for <origin rpy> (yourdfpy's parse) and for the mount."""
    want = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])
    assert np.allclose(rpy_matrix((np.pi / 2, 0, np.pi / 2)), want, atol=1e-15)
    f = tmp_path / "r.urdf"
    f.write_text(urdf_text('<link name="a"/><link name="b"/><link name="c"/>',
                           revolute("j", "a", "b") + '<joint name="f" type="fixed"><parent link="b"/>'
                           '<child link="c"/><origin xyz="1 2 3" rpy="1.5707963267948966 0 1.5707963267948966"/>'
                           '</joint>'))
    arm = load_arm(f, mount_translate=(0, 0, 1), mount_rpy=(np.pi / 2, 0, np.pi / 2), source="r.urdf")
    fixed = next(j for j in arm.tree if j.name == "f")
    assert np.allclose(fixed.origin[:3, :3], want, atol=1e-15) and fixed.origin[:3, 3].tolist() == [1, 2, 3]
    assert np.allclose(arm.mount[:3, :3], want, atol=1e-15) and arm.mount[:3, 3].tolist() == [0, 0, 1]


def test_axes_are_normalised_and_joint_order_is_urdf_order(tmp_path):
    f = tmp_path / "r.urdf"
    f.write_text(urdf_text('<link name="a"/><link name="b"/><link name="c"/><link name="d"/>',
                           '<joint name="z" type="continuous"><parent link="a"/><child link="b"/>'
                           '<axis xyz="0 0 3"/></joint>'
                           '<joint name="y" type="prismatic"><parent link="a"/><child link="c"/>'
                           '<axis xyz="0 2 0"/><limit lower="-0.5" upper="0.25"/></joint>'
                           '<joint name="x" type="fixed"><parent link="c"/><child link="d"/></joint>'))
    arm = load_arm(f, source="r.urdf")
    assert arm.joints == ["z", "y"] and arm.kinds == ["continuous", "prismatic"]
    assert arm.lower.tolist() == [-np.inf, -0.5] and arm.upper.tolist() == [np.inf, 0.25]
    assert [j.axis.tolist() for j in arm.tree if j.index >= 0] == [[0, 0, 1], [0, 1, 0]]
    assert arm.links == [] and arm.shapes == []


def test_ignore_links_leaves_their_shapes_out():
    arm = load_arm(OURS, ignore_links=["base_link", "gripper_link"], source="ur5.urdf")
    assert arm.links == UR5_LINKS[1:] and not arm.shapes_of("base_link")


# --- mesh lookup ----------------------------------------------------------------------------------------------------

def check_mesh(arm, bounds: np.ndarray) -> None:
    (s,) = arm.shapes
    assert s.kind == "mesh" and s.link == "b"
    assert np.allclose([s.vertices.min(axis=0), s.vertices.max(axis=0)], 2 * bounds)  # scale="2 2 2"
    assert len(s.faces) == 12


def test_package_uri_through_the_mapping(tmp_path):
    b = write_box_stl(tmp_path / "elsewhere" / "meshes" / "box.stl")
    f = mesh_arm(tmp_path, "package://my_pkg/meshes/box.stl")
    check_mesh(load_arm(f, packages={"my_pkg": tmp_path / "elsewhere"}, source="arm.urdf"), b)


def test_package_uri_found_above_the_urdf(tmp_path):
    # the URDF is tmp/robot/urdf/arm.urdf; the package folder 'robot' is its grandparent ...
    b = write_box_stl(tmp_path / "robot" / "meshes" / "box.stl")
    check_mesh(load_arm(mesh_arm(tmp_path, "package://robot/meshes/box.stl"), source="arm.urdf"), b)
    # ... or a folder 'other_pkg' beside one of its ancestors
    b = write_box_stl(tmp_path / "other_pkg" / "m" / "box.stl")
    check_mesh(load_arm(mesh_arm(tmp_path, "package://other_pkg/m/box.stl"), source="arm.urdf"), b)


def test_package_uri_on_ros_package_path(tmp_path, monkeypatch):
    b = write_box_stl(tmp_path / "ws" / "src" / "desc" / "box.stl")
    f = mesh_arm(tmp_path, "package://desc/box.stl")
    monkeypatch.setenv("ROS_PACKAGE_PATH", os.pathsep.join([str(tmp_path / "nothing"), str(tmp_path / "ws" / "src")]))
    check_mesh(load_arm(f, source="arm.urdf"), b)


def test_file_uri_and_relative_paths(tmp_path):
    b = write_box_stl(tmp_path / "robot" / "meshes" / "box.stl")
    check_mesh(load_arm(mesh_arm(tmp_path, "../meshes/box.stl"), source="arm.urdf"), b)
    check_mesh(load_arm(mesh_arm(tmp_path, (tmp_path / "robot" / "meshes" / "box.stl").as_uri()),
                        source="arm.urdf"), b)


def test_an_absent_visual_mesh_does_not_matter(tmp_path):
    b = write_box_stl(tmp_path / "robot" / "meshes" / "box.stl")
    f = mesh_arm(tmp_path, "../meshes/box.stl", visual="package://nowhere/visual/arm.dae")
    check_mesh(load_arm(f, source="arm.urdf"), b)


# --- refused input: one line naming the file, the thing, the value ---------------------------------------------

def refused(f: Path, **kw) -> str:
    with pytest.raises(ArmError) as e:
        load_arm(f, source=f.name, **kw)
    msg = str(e.value)
    assert isinstance(e.value, InputError) and "\n" not in msg and msg.startswith(f.name)
    return msg


def test_missing_mesh_names_link_uri_and_places(tmp_path, monkeypatch):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    msg = refused(mesh_arm(tmp_path, "package://robot/meshes/gone.stl"))
    assert "link 'b'" in msg and "'package://robot/meshes/gone.stl' not found" in msg
    assert str(tmp_path / "robot" / "meshes" / "gone.stl") in msg
    msg = refused(mesh_arm(tmp_path, "package://nopkg/x.stl"))
    assert "no package 'nopkg'" in msg
    assert "'gone.stl' not found" in refused(mesh_arm(tmp_path, "gone.stl"))


def test_unreadable_mesh(tmp_path):
    (tmp_path / "robot" / "urdf").mkdir(parents=True)
    (tmp_path / "robot" / "urdf" / "bad.stl").write_bytes(b"solid x\n this is not an stl\n")
    msg = refused(mesh_arm(tmp_path, "bad.stl"))
    assert "link 'b'" in msg and "'bad.stl'" in msg


def test_mimic_joint(tmp_path):
    f = tmp_path / "m.urdf"
    f.write_text(urdf_text('<link name="a"/><link name="b"/><link name="c"/>',
                           revolute("j", "a", "b") + revolute("elbow_joint", "b", "c", '<mimic joint="j"/>')))
    assert "joint 'elbow_joint' is a mimic joint (of 'j'): not supported" in refused(f)


def test_unknown_ignored_link():
    msg = refused(OURS, ignore_links=["gripper"])
    assert "ignore_links: no link 'gripper'" in msg and "gripper_link" in msg


def test_malformed_xml_names_the_line(tmp_path):
    f = tmp_path / "x.urdf"
    f.write_text('<?xml version="1.0"?>\n<robot name="t">\n<link name="a">\n</robot>\n')
    msg = refused(f)
    assert msg.startswith("x.urdf:4: malformed XML")


def test_no_actuated_joint(tmp_path):
    f = tmp_path / "n.urdf"
    f.write_text(urdf_text('<link name="a"/><link name="b"/>',
                           '<joint name="f" type="fixed"><parent link="a"/><child link="b"/></joint>'))
    assert "no actuated joint" in refused(f)


def test_several_parents_and_loops(tmp_path):
    f = tmp_path / "p.urdf"
    f.write_text(urdf_text('<link name="a"/><link name="b"/><link name="c"/>',
                           revolute("j1", "a", "b") + revolute("j2", "a", "c") + revolute("j3", "b", "c")))
    assert "link 'c' has several parents (joints 'j2' and 'j3')" in refused(f)
    f.write_text(urdf_text('<link name="a"/><link name="b"/><link name="c"/><link name="d"/>',
                           revolute("j1", "a", "b") + revolute("j2", "c", "d") + revolute("j3", "d", "c")))
    assert "links c, d are not connected to the root link 'a'" in refused(f)
    f.write_text(urdf_text('<link name="a"/><link name="b"/>', revolute("j1", "a", "b") + revolute("j2", "b", "a")))
    assert "every link has a parent" in refused(f)


@pytest.mark.parametrize("body,match", [
    (revolute("j", "a", "zz"), "joint 'j': child link 'zz' is not defined"),
    ('<joint name="j" type="floating"><parent link="a"/><child link="b"/></joint>', "type 'floating': not supported"),
    ('<joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>', "has no <limit>"),
    ('<joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="1" upper="-1"/></joint>',
     "not a finite range"),
    ('<joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/></joint>',
     "nonzero 3-vector"),
    ('<joint name="j" type="continuous"><parent link="a"/></joint>', "joint 'j' has no <child link=...>"),
    ('<joint name="j" type="continuous"><parent link="a"/><child link="b"/><origin xyz="1 x 2"/></joint>',
     "not a valid URDF"),
])
def test_bad_joints(tmp_path, body, match):
    f = tmp_path / "j.urdf"
    f.write_text(urdf_text('<link name="a"/><link name="b"/>', body))
    assert match in refused(f)


@pytest.mark.parametrize("geometry,match", [
    ("", "needs a <geometry>"),
    ("<geometry><capsule radius='1' length='1'/></geometry>", "got ['capsule']"),
    ("<geometry><cylinder radius='1'/></geometry>", "<cylinder> has no 'length'"),
    ("<geometry><sphere radius='-1'/></geometry>", "must be finite and not negative"),
    ("<geometry><box size='1 2'/></geometry>", "needs 3 numbers"),
])
def test_bad_collisions(tmp_path, geometry, match):
    f = tmp_path / "c.urdf"
    f.write_text(urdf_text(f'<link name="a"/><link name="b"><collision>{geometry}</collision></link>',
                           revolute("j", "a", "b")))
    assert match in refused(f)


def test_missing_file_and_bad_mount(tmp_path):
    assert "URDF file not found" in refused(tmp_path / "none.urdf")
    assert "mount rpy must be 3 finite numbers" in refused(OURS, mount_rpy=(0, 0))
