"""The terminal: the verdict first in the cell's words, notes once before it, what next, wrote PATH."""


from conftest import cli, EXAMPLES

PP = EXAMPLES / "pick_and_place"


def test_unsafe_in_segment_terms(tmp_path):
    p = cli("verify", PP / "collision.toml", "--backend", "explicit", "--base", 4, "--max", 128,
            "--json", tmp_path / "r.json")
    assert p.returncode == 1
    lines = p.stdout.splitlines()
    v = next(i for i, l in enumerate(lines) if l.startswith("UNSAFE"))
    # to_place_large runs from x = 0.75; the contact is at x = 0.861; pose 84 is its 12th pose of 51
    assert lines[v].startswith("UNSAFE: the gripper touches the cell: first contact on segment 'to_place_large', "
                               "0.111 m along it (between poses 12 and 13 of 51), at [0.861, 0.700, 0.830] m")
    notes = [i for i, l in enumerate(lines) if l.startswith("note: ")]
    assert notes and max(notes) < v and any("OR-pooling" in lines[i] for i in notes)
    assert len([l for l in lines if "OR-pooling" in l]) == 1  # once
    assert "pose 84 to 85" in p.stdout  # the global ids in a detail line
    assert any(l.startswith("what next: ") for l in lines[v:])
    assert f"wrote {tmp_path / 'r.json'}" in p.stderr


def test_timeout_wording_and_what_next():
    p = cli("verify", PP / "collision.toml", "--max", 128, "--base", 2, "--timeout", "0.000001")
    assert p.returncode == 2
    assert "timeout after 1e-06 s (the limit you gave" in p.stdout
    assert "what next: give it more time (--timeout)" in p.stdout


def test_contact_location_in_json(tmp_path):
    import json
    p = cli("verify", PP / "collision.toml", "--max", 128, "--quiet", "--json", tmp_path / "r.json")
    k = json.loads((tmp_path / "r.json").read_text())["counterexample"]["contact"]
    assert (k["from_pose"], k["to_pose"]) == (84, 85)
    assert k["segment_pose"] == [12, 13] and k["segment_poses"] == 51
    assert abs(k["segment_distance"] - (k["position"][0] - 0.75)) < 1e-6
    assert p.stdout.startswith("UNSAFE: the gripper touches the cell")


def test_boxes_obstacle_is_named(tmp_path):
    f = tmp_path / "boxes.toml"
    f.write_text("""name = "wall"
[environment]
boxes = [{min = [0.45, 0.0, 0.0], max = [0.55, 1.0, 1.0], name = "the wall"}]
bounds = {min = [0, 0, 0], size = 1.0}
resolution = 32
[robot]
radius = 0.05
[motion]
step = 0.02
[[motion.segment]]
name = "across"
waypoints = [[0.1, 0.5, 0.5], [0.9, 0.5, 0.5]]
""")
    p = cli("verify", f, "--quiet")
    assert p.returncode == 1
    # the sphere (r 0.05) first meets the voxel boundary at 0.4375 (the wall's voxels start there), at x = 0.3875
    assert p.stdout.startswith("UNSAFE: the gripper touches 'the wall': first contact on segment 'across', "
                               "0.287 m along it"), p.stdout
