"""Grid sources other than binvox, Max reduction, and scenarios built on them."""

import numpy as np
import pytest

from voxcegar.core.environment import load_grid, max_grid
from voxcegar.core.grid import GridError, rasterize_boxes
from voxcegar.core.result import Verdict
from voxcegar.core.scenario import load_scenario
from workflow import verify

SCENARIO = """
name = "{name}"
[environment]
{env}
[robot]
radius = 0.05
[motion]
step = 0.02
[[motion.segment]]
name = "sweep"
waypoints = [[0.1, 0.5, 0.5], [0.9, 0.5, {z}]]
"""


def write(tmp_path, env, z=0.5, name="t"):
    f = tmp_path / f"{name}.toml"
    f.write_text(SCENARIO.format(name=name, env=env, z=z))
    return f


def test_boxes_are_rasterised_conservatively():
    g = rasterize_boxes([((0.25, 0.25, 0.25), (0.5, 0.3, 0.26))], (0, 0, 0), 1.0, 8)
    # a face on a voxel boundary touches the voxel beyond it too, on both sides: x = 0.25 (boundary 2)
    # and 0.5 (boundary 4) give voxels 1..4; y and z start on boundary 2 and end inside voxel 2: 1..2
    assert g.occupancy[1:5, 1:3, 1:3].all() and g.solid == 4 * 2 * 2


def test_boxes_scenario_collides_and_clears(tmp_path):
    env = 'boxes = [{min = [0.45, 0.4, 0.0], max = [0.55, 0.6, 0.6], name = "post"}]\n' \
          'bounds = {min = [0.0, 0.0, 0.0], size = 1.0}\nresolution = 64'
    hit = write(tmp_path, env, z=0.5, name="hit")
    o = verify(hit, base=2, max_res=64)
    assert o.verdict is Verdict.UNSAFE and o.counterexample.real
    x = o.counterexample.steps[-1]["position"][0]
    # first contact: within radius + half a step + the stencil's looseness before the post
    assert 0.45 - 0.05 - 0.01 - 64 ** -1 <= x <= 0.45
    clear = write(tmp_path, env, z=0.8, name="clear")
    clear.write_text(clear.read_text().replace("[[0.1, 0.5, 0.5]", "[[0.1, 0.5, 0.8]"))
    assert verify(clear, base=2, max_res=64).verdict is Verdict.SAFE


def test_npy_padded_to_power_of_two_keeps_frame(tmp_path):
    occ = np.zeros((5, 6, 3), dtype=bool)
    occ[4, 5, 2] = True
    np.save(tmp_path / "g.npy", occ)
    f = write(tmp_path, 'npy = "g.npy"\ntranslate = [0.0, 0.0, 0.0]\nvoxel_size = 0.2')
    grid, notes = load_grid(load_scenario(f).environment)
    assert grid.resolution == 8 and grid.voxel_size == pytest.approx(0.2) and grid.occupancy[4, 5, 2]
    assert grid.solid == 1 and any("padded" in n for n in notes)


def test_max_pooling_and_limits():
    g = rasterize_boxes([((0.1, 0.1, 0.1), (0.12, 0.12, 0.12))], (0, 0, 0), 1.0, 32)
    small, notes = max_grid(g, 4, "s.toml")
    assert small.resolution == 4 and small.occupancy[0, 0, 0] and small.solid == 1 and notes
    same, notes = max_grid(g, None, "s.toml")
    assert same is g and not notes
    with pytest.raises(GridError, match="max = 64"):
        max_grid(g, 64, "s.toml")
    with pytest.raises(GridError, match="power of two"):
        max_grid(g, 12, "s.toml")


def test_motion_outside_the_grid_is_free_with_a_warning(tmp_path):
    env = 'boxes = [{min = [0.45, 0.4, 0.0], max = [0.55, 0.6, 0.1]}]\n' \
          'bounds = {min = [0.0, 0.0, 0.0], size = 1.0}\nresolution = 16'
    f = write(tmp_path, env)
    f.write_text(f.read_text().replace("[0.9, 0.5, 0.5]", "[1.5, 0.5, 0.5]"))
    from workflow import problem_for
    p = problem_for(f, 16)
    assert any("outside the grid" in w for w in p.warnings)
    assert verify(f, base=2, max_res=16).verdict is Verdict.SAFE


def test_a_second_sphere_finds_what_the_first_misses(tmp_path):
    env = 'boxes = [{min = [0.4, 0.0, 0.68], max = [0.6, 1.0, 0.75], name = "bar"}]\n' \
          'bounds = {min = [0.0, 0.0, 0.0], size = 1.0}\nresolution = 64'
    one = write(tmp_path, env, name="one")
    assert verify(one, base=2, max_res=64).verdict is Verdict.SAFE
    two = tmp_path / "two.toml"
    two.write_text(one.read_text().replace(
        "radius = 0.05", "spheres = [{offset = [0.0, 0.0, 0.0], radius = 0.05}, "
                         "{offset = [0.0, 0.0, 0.15], radius = 0.05}]"))
    o = verify(two, base=2, max_res=64)
    assert o.verdict is Verdict.UNSAFE and o.counterexample.real
    assert o.counterexample.probe_voxel[2] >= int(0.6 * 64)  # the wrist sphere, up at the bar
