"""`place` and `units` in the single-source form: the same as one [[environment.part]] (the issue: "Every kind
takes `units` and `place`"); both forms give the same grid, with and without environment.bounds/resolution."""

from __future__ import annotations

import numpy as np
import pytest

from voxcegar.core.binvox import write_binvox
from voxcegar.core.environment import load_grid
from voxcegar.core.grid import VoxelGrid
from voxcegar.core.scenario import ScenarioError, load_scenario

ROBOT = '[robot]\nradius = 0.04\n[motion]\nstep = 0.05\n[[motion.segment]]\nname = "s"\n' \
        'waypoints = [[0.1, 0.1, 0.1], [0.2, 0.1, 0.1]]\n'
SRC = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (2, 3, 1)]


@pytest.fixture
def files(tmp_path):
    occ = np.zeros((4, 4, 4), dtype=bool)
    for v in SRC:
        occ[v] = True
    write_binvox(VoxelGrid(occ, np.zeros(3), 0.4), tmp_path / "part.binvox")
    np.save(tmp_path / "part.npy", occ)
    (tmp_path / "scan.xyz").write_text("-0.25 -0.35 0.75\n-0.25 -0.35 1.02\n")
    return tmp_path


def _grid(d, name, env):
    f = d / f"{name}.toml"
    f.write_text("[environment]\n" + env + ROBOT)
    sc = load_scenario(f)
    return sc.environment, load_grid(sc.environment, str(f))[0]


CASES = [
    # (single form, the same as one part)
    ('binvox = "part.binvox"\nplace = { translate = [0.5, 0.3, 0.2], rotate = [0, 0, 90], degrees = true }\n',
     'binvox = "part.binvox"\nplace = { translate = [0.5, 0.3, 0.2], rotate = [0, 0, 90], degrees = true }\n', ""),
    ('binvox = "part.binvox"\nunits = "cm"\nbounds = { min = [0, 0, 0], size = 1.6 }\nresolution = 16\n'
     'place = { translate = [0.5, 0.3, 0.2] }\n',
     'binvox = "part.binvox"\nunits = "cm"\nplace = { translate = [0.5, 0.3, 0.2] }\n',
     "bounds = { min = [0, 0, 0], size = 1.6 }\nresolution = 16\n"),
    ('npy = "part.npy"\nvoxel_size = 0.1\ntranslate = [0.1, 0, 0]\nunits = "mm"\n'
     'place = { translate = [1, 1, 1], quaternion = [0, 0, 1, 0] }\n',
     'npy = "part.npy"\nvoxel_size = 0.1\ntranslate = [0.1, 0, 0]\nunits = "mm"\n'
     'place = { translate = [1, 1, 1], quaternion = [0, 0, 1, 0] }\n', ""),
    ('pointcloud = "scan.xyz"\nresolution = 16\nbounds = { min = [0, 0, 0], size = 1.6 }\nmargin = 0.04\n'
     'place = { translate = [1.0, 0.0, 0.0], quaternion = [0, 0, 1, 0] }\n',
     'pointcloud = "scan.xyz"\nmargin = 0.04\nplace = { translate = [1.0, 0.0, 0.0], quaternion = [0, 0, 1, 0] }\n',
     "bounds = { min = [0, 0, 0], size = 1.6 }\nresolution = 16\n"),
    ('boxes = [{min = [0, 0, 0], max = [0.2, 0.1, 0.3]}]\nbounds = { min = [-1, -1, -1], size = 2 }\n'
     'resolution = 32\nplace = { translate = [0.3, 0, 0], rotate = [0, 0, 45], degrees = true }\n',
     'boxes = [{min = [0, 0, 0], max = [0.2, 0.1, 0.3]}]\n'
     'place = { translate = [0.3, 0, 0], rotate = [0, 0, 45], degrees = true }\n',
     "bounds = { min = [-1, -1, -1], size = 2 }\nresolution = 32\n"),
]


@pytest.mark.parametrize("single, part, frame", CASES, ids=["binvox-rot", "binvox-units", "npy", "cloud", "boxes"])
def test_single_form_with_place_is_one_part(files, single, part, frame):
    env1, g1 = _grid(files, "single", single)
    env2, g2 = _grid(files, "part", frame + "[[environment.part]]\n" + part)
    assert env1.kind == env2.kind == "composed" and len(env1.parts) == 1
    assert g1.resolution == g2.resolution and g1.occupancy.any()
    assert np.array_equal(g1.occupancy, g2.occupancy)
    np.testing.assert_array_equal(g1.translate, g2.translate)
    assert g1.scale == g2.scale


def test_identity_place_keeps_every_solid_voxel(files):
    """place = {} on a binvox: one part on the binvox's own lattice; its SOLID voxels are those of the file."""
    _, plain = _grid(files, "plain", 'binvox = "part.binvox"\n')
    _, placed = _grid(files, "placed", 'binvox = "part.binvox"\nplace = {}\n')
    pts = lambda g: {tuple(np.round(g.translate + (np.array(v) + 0.5) * g.voxel_size, 9))
                     for v in np.argwhere(g.occupancy).tolist()}
    assert pts(plain) == pts(placed)


def test_without_place_or_units_the_single_form_is_unchanged(files):
    env, _ = _grid(files, "plain", 'binvox = "part.binvox"\n')
    assert env.kind == "binvox" and env.source is not None


@pytest.mark.parametrize("env, key, words", [
    ('binvox = "part.binvox"\nplace = { translate = [0, 0] }\n', "environment.place.translate", "3 coordinates"),
    ('binvox = "part.binvox"\nunits = "ft"\n', "environment.units", "unknown unit"),
    ('binvox = "part.binvox"\nplace = {}\nmargin = 1\n', "environment.margin", "single form is one part"),
])
def test_errors_name_the_key(files, env, key, words):
    f = files / "bad.toml"
    f.write_text("[environment]\n" + env + ROBOT)
    with pytest.raises(ScenarioError) as ei:
        load_scenario(f)
    assert ei.value.key == key and words in str(ei.value) and "\n" not in str(ei.value)
