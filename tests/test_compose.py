"""Composition and placement: a composed cell (binvox + mesh + point cloud, each placed) equals the same cell
written as one grid by hand, and verifies the same on every backend; rotated parts are conservative."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import need, require_backend
from voxcegar.core.binvox import write_binvox
from voxcegar.core.environment import load_grid
from voxcegar.core.grid import GridError, VoxelGrid
from voxcegar.core.scenario import ScenarioError, load_scenario
from workflow import verify

N, V = 16, 0.1   # the common grid: 16^3 voxels of 0.1 m from the origin
SRC = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (2, 3, 1)]   # SOLID voxels of a 4^3 binvox, 0.1 m voxels
POINTS = [(-0.25, -0.35, 0.75), (-0.25, -0.35, 1.02)]          # the cloud, in its own frame
MOTIONS = {"hit": [[0.2, 1.05, 0.45], [1.5, 1.05, 0.45]], "clear": [[0.2, 0.2, 1.45], [1.4, 1.4, 1.45]]}


def expected() -> np.ndarray:
    """The cell by hand. binvox voxel (i, j, k) rotated 90 deg about z ((x, y) -> (-y, x)) and moved by
    (0.5, 0.3, 0.2) spans x in [0.5 - (j + 1) 0.1, 0.5 - j 0.1]: index 4 - j; y index 3 + i; z 2 + k.
    The mesh box spans 0.96 .. 1.14 in x and y (indices 9..11) and 0.36 .. 0.54 in z (3..5), filled.
    The points, turned 180 deg about z and moved by (1, 0, 0): (1.25, 0.35, 0.75) -> voxel (12, 3, 7); with
    margin 0.04, (1.25, 0.35, 1.02) reaches z 0.98 .. 1.06: voxels (12, 3, 9) and (12, 3, 10)."""
    e = np.zeros((N, N, N), dtype=bool)
    for i, j, k in SRC:
        e[4 - j, 3 + i, 2 + k] = True
    e[9:12, 9:12, 3:6] = True
    e[12, 3, 7] = e[12, 3, 9] = e[12, 3, 10] = True
    return e


@pytest.fixture
def cell(tmp_path):
    tm = need("trimesh")
    occ = np.zeros((4, 4, 4), dtype=bool)
    for v in SRC:
        occ[v] = True
    write_binvox(VoxelGrid(occ, np.zeros(3), 0.4), tmp_path / "part.binvox")
    box = tm.creation.box(extents=[180.0, 180.0, 180.0])   # millimetres, centred on the origin
    box.export(tmp_path / "fixture.stl")
    (tmp_path / "scan.xyz").write_text("# x y z\n" + "\n".join(" ".join(map(str, p)) for p in POINTS) + "\n")
    np.save(tmp_path / "one.npy", expected())

    def write(name, motion, env=None):
        env = env or (f'[environment]\nbounds = {{min = [0, 0, 0], size = {N * V}}}\nresolution = {N}\n'
                      '[[environment.part]]\nbinvox = "part.binvox"\n'
                      'place = { translate = [0.5, 0.3, 0.2], rotate = [0, 0, 90], degrees = true }\n'
                      '[[environment.part]]\nmesh = "fixture.stl"\nunits = "mm"\n'
                      'place = { translate = [1.05, 1.05, 0.45] }\n'
                      '[[environment.part]]\npointcloud = "scan.xyz"\nmargin = 0.04\n'
                      'place = { translate = [1.0, 0.0, 0.0], quaternion = [0, 0, 1, 0] }\n')
        f = tmp_path / f"{name}.toml"
        f.write_text(env + f'[robot]\nradius = 0.04\n[motion]\nstep = 0.05\n'
                           f'[[motion.segment]]\nname = "s"\nwaypoints = {MOTIONS[motion]}\n')
        return f

    one = '[environment]\nnpy = "one.npy"\ntranslate = [0, 0, 0]\nvoxel_size = 0.1\n'
    return {m: (write(f"composed_{m}", m), write(f"one_{m}", m, one)) for m in MOTIONS}


def test_composed_cell_equals_the_cell_written_as_one_grid(cell):
    composed, one = cell["hit"]
    g, notes = load_grid(load_scenario(composed).environment, str(composed))
    assert g.resolution == N and g.voxel_size == pytest.approx(V)
    assert np.array_equal(g.occupancy, expected()), np.argwhere(g.occupancy ^ expected()).tolist()
    h, _ = load_grid(load_scenario(one).environment, str(one))
    assert np.array_equal(g.occupancy, h.occupancy)


@pytest.mark.parametrize("backend", ["explicit", "nusmv", "bmc"])
@pytest.mark.parametrize("motion", sorted(MOTIONS))
def test_composed_and_one_grid_verify_alike_on_every_backend(cell, backend, motion):
    require_backend(backend)
    composed, one = cell[motion]
    a = verify(composed, base=2, max_res=N, backend=backend)
    b = verify(one, base=2, max_res=N, backend=backend)
    assert a.verdict is b.verdict
    assert a.verdict.name == ("UNSAFE" if motion == "hit" else "SAFE")
    if a.counterexample is not None:
        assert (a.counterexample.length, a.counterexample.pose) == (b.counterexample.length, b.counterexample.pose)


@pytest.mark.parametrize("yaw", [17.0, 45.0, 123.4])
def test_a_rotated_binvox_is_resampled_conservatively(tmp_path, yaw):
    """Every point of every SOLID source voxel (corners and random points, placed with our own rotation
    matrix) lies in a SOLID voxel of the composed grid."""
    rng = np.random.default_rng(3)
    occ = rng.random((6, 6, 6)) < 0.3
    write_binvox(VoxelGrid(occ, np.array([-0.3, -0.3, 0.0]), 0.6), tmp_path / "g.binvox")
    f = tmp_path / "r.toml"
    f.write_text(f'[environment]\nbounds = {{min = [-1, -1, -1], size = 2}}\nresolution = 64\n'
                 f'[[environment.part]]\nbinvox = "g.binvox"\n'
                 f'place = {{ translate = [0.013, -0.021, 0.1], rotate = [5, 0, {yaw}], degrees = true }}\n'
                 f'[robot]\nradius = 0.01\n[motion]\nstep = 0.1\n'
                 f'[[motion.segment]]\nname = "s"\nwaypoints = [[0.9, 0.9, 0.9], [0.9, 0.9, 0.8]]\n')
    g, _ = load_grid(load_scenario(f).environment, str(f))
    r, y = math.radians(5), math.radians(yaw)
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    m = rz @ rx
    solid = np.argwhere(occ)
    corners = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)], dtype=float)
    samples = np.concatenate([(solid[:, None, :] + corners[None]).reshape(-1, 3),
                              (solid[:, None, :] + rng.random((len(solid), 20, 3))).reshape(-1, 3)])
    world = (samples * 0.1 + [-0.3, -0.3, 0.0]) @ m.T + [0.013, -0.021, 0.1]
    u = (world + 1) / (2 / 64)
    # a point on a voxel face belongs to both neighbours: it is covered if either is SOLID
    for p in u:
        cand = [np.unique([math.floor(c - 1e-9), math.floor(c + 1e-9)]) for c in p]
        assert any(g.occupancy[a, b, c] for a in cand[0] for b in cand[1] for c in cand[2]), p
    assert g.solid < 8 * occ.sum() * 27   # conservative, not everything


def test_a_part_outside_the_bounds_is_an_error(cell, tmp_path):
    f = tmp_path / "out.toml"
    composed = cell["hit"][0].read_text().replace("translate = [1.05, 1.05, 0.45]", "translate = [1.55, 1.05, 0.45]")
    f.write_text(composed)
    with pytest.raises(GridError, match="outside environment.bounds"):
        load_grid(load_scenario(f).environment, str(f))


@pytest.mark.parametrize("bad, key, words", [
    ('place = { translate = [0.5, 0.3, 0.2], rotate = [0, 0, 90], degrees = true }',
     "environment.part[0].place.quaternion", "unit length"),
    ('units = "mm"\nunits2 = 1', "environment.part[0].units2", "unknown key for a binvox part"),
])
def test_bad_part_keys_are_one_line(cell, tmp_path, bad, key, words):
    text = cell["hit"][0].read_text()
    repl = 'place = { quaternion = [0, 0, 1, 1] }' if "quaternion" in key else bad
    f = tmp_path / "bad.toml"
    f.write_text(text.replace('place = { translate = [0.5, 0.3, 0.2], rotate = [0, 0, 90], degrees = true }', repl, 1))
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert key in str(e.value) and words in str(e.value) and "\n" not in str(e.value)
