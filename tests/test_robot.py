"""The [robot] section: one sphere or several."""

import pytest

from voxcegar.core.scenario import ScenarioError, load_scenario

BASE = """
[environment]
boxes = [{min = [0.4, 0.4, 0.4], max = [0.5, 0.5, 0.5]}]
bounds = {min = [0.0, 0.0, 0.0], size = 1.0}
resolution = 8
[robot]
ROBOT
[motion]
step = 0.05
[[motion.segment]]
name = "s"
waypoints = [[0.1, 0.1, 0.1], [0.2, 0.2, 0.2]]
"""


def load(tmp_path, robot):
    f = tmp_path / "r.toml"
    f.write_text(BASE.replace("ROBOT", robot))
    return load_scenario(f)


def test_spheres_load_with_offsets(tmp_path):
    sc = load(tmp_path, "spheres = [{offset = [0, 0, 0], radius = 0.04}, {offset = [0, 0, 0.1], radius = 0.02}]")
    assert sc.spheres == [((0.0, 0.0, 0.0), 0.04), ((0.0, 0.0, 0.1), 0.02)] and sc.radius == 0.04
    assert load(tmp_path, "radius = 0.03").spheres == [((0.0, 0.0, 0.0), 0.03)]


@pytest.mark.parametrize("robot,key,match", [
    ("radius = 0.03\nspheres = []", "robot", "not both"),
    ("spheres = []", "robot.spheres", "at least one"),
    ("spheres = [{offset = [0, 0], radius = 0.1}]", "robot.spheres[0].offset", "3 coordinates"),
    ("spheres = [{offset = [0, 0, 0], radius = -0.1}]", "robot.spheres[0].radius", "positive"),
    ("spheres = [{offset = [0, 0, 0]}]", "robot.spheres[0].radius", "missing"),
    ("spheres = [{offset = [0, 0, 0], radius = 0.1, colour = 'red'}]", "robot.spheres[0].colour", "unknown key"),
    ("", "robot.radius", "missing"),
])
def test_bad_robot(tmp_path, robot, key, match):
    with pytest.raises(ScenarioError, match=match) as e:
        load(tmp_path, robot)
    assert key in str(e.value) and "\n" not in str(e.value)
