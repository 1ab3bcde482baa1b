"""Soundness of the collision geometry, and model == geometry."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from voxcegar.core.abstraction import Abstraction
from voxcegar.core.encode import AbstractionView, build_model
from voxcegar.core.geometry import Stencil
from voxcegar.core.grid import VoxelGrid
from voxcegar.core.model import evaluate
from voxcegar.core.motion import build_pose_graph, sample_polyline
from voxcegar.core.plugins import get_encoding


def test_sampling_keeps_end_points_and_respects_step():
    wp = np.array([[0, 0, 0], [1, 0, 0], [1, 0.35, 0], [1, 0.35, 0]], dtype=float)
    poses = sample_polyline(wp, 0.1)
    assert np.allclose(poses[0], wp[0]) and np.allclose(poses[-1], wp[-1])
    assert any(np.allclose(p, wp[1]) for p in poses)
    assert np.linalg.norm(np.diff(poses, axis=0), axis=1).max() <= 0.1 + 1e-12


@st.composite
def scenes(draw):
    res = draw(st.sampled_from([4, 8, 16]))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    occ = rng.random((res,) * 3) < draw(st.floats(0.005, 0.05))
    radius = draw(st.floats(0.01, 0.15))
    step = draw(st.floats(0.01, 0.2))
    pts = rng.uniform(-0.1, 1.1, size=(draw(st.integers(2, 4)), 3))
    return VoxelGrid(occ, np.zeros(3), 1.0), radius, step, pts, seed


@settings(max_examples=40, deadline=None)
@given(scenes())
def test_no_collision_along_the_motion_is_missed(scene):
    """Brute force: points inside the sphere at many positions between the poses."""
    grid, radius, step, pts, seed = scene
    graph = build_pose_graph([("s", pts)], "s", {"s": []}, step)
    st_ = Stencil.build(graph.positions, grid.translate, grid.voxel_size, grid.resolution, radius,
                        graph.max_spacing())
    touched = set()
    for p in range(graph.n_poses):
        touched.update(map(tuple, st_.touched(p).tolist()))
    rng = np.random.default_rng(seed + 1)
    # dense positions along the polyline (finer than the poses) and points in each sphere
    fine = sample_polyline(pts, step / 7)
    dirs = rng.normal(size=(64, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    offs = np.concatenate([dirs * radius, dirs * radius * rng.random((64, 1)), np.zeros((1, 3))])
    cloud = (fine[:, None, :] + offs[None, :, :]).reshape(-1, 3)
    vox = np.floor((cloud - grid.translate) / grid.voxel_size).astype(int)
    inside = np.all((vox >= 0) & (vox < grid.resolution), axis=1)
    for v in map(tuple, vox[inside].tolist()):
        if grid.occupancy[v]:
            assert v in touched, f"solid voxel {v} met by the moving sphere is not in the stencil"


@pytest.mark.parametrize("encoding", ["flat", "boxes", "table"])
@pytest.mark.parametrize("base", [1, 2, 8])
def test_model_hit_equals_geometry(encoding, base):
    """The reference evaluator of the model finds exactly the poses the numpy geometry finds."""
    rng = np.random.default_rng(7)
    occ = rng.random((8, 8, 8)) < 0.04
    grid = VoxelGrid(occ, np.array([-0.5, 0.0, 0.2]), 2.0)
    pts = np.array([[-0.4, 0.1, 0.3], [1.2, 1.5, 1.9], [0.3, 1.9, 0.4]])
    graph = build_pose_graph([("a", pts)], "a", {"a": []}, 0.2)
    stn = Stencil.build(graph.positions, grid.translate, grid.voxel_size, 8, 0.21, graph.max_spacing())
    a = Abstraction(grid, base)
    model = build_model(graph, stn, AbstractionView(a, stn.envelope()), get_encoding(encoding)())
    off = stn.offsets()
    values, _ = a.export()
    for p in range(graph.n_poses):
        env = {"pose": np.int64(p), "ox": off[:, 0], "oy": off[:, 1], "oz": off[:, 2]}
        hit = np.asarray(evaluate(model.defines["hit"], env, model))
        vox = stn.touched(p)
        expect = bool(values[vox[:, 0], vox[:, 1], vox[:, 2]].any()) if len(vox) else False
        assert bool(hit.any()) == expect, f"pose {p}"


def test_several_spheres_model_equals_geometry_and_union():
    rng = np.random.default_rng(11)
    occ = rng.random((16, 16, 16)) < 0.02
    grid = VoxelGrid(occ, np.zeros(3), 1.0)
    pts = np.array([[0.1, 0.2, 0.3], [0.9, 0.7, 0.6]])
    graph = build_pose_graph([("a", pts)], "a", {"a": []}, 0.05)
    spheres = [((0.0, 0.0, 0.0), 0.06), ((0.0, 0.0, 0.15), 0.03), ((0.1, 0.0, 0.0), 0.02)]
    stn = Stencil.build(graph.positions, grid.translate, grid.voxel_size, 16, spheres, graph.max_spacing())
    singles = [Stencil.build(graph.positions + np.asarray(o), grid.translate, grid.voxel_size, 16, r,
                             graph.max_spacing()) for o, r in spheres]
    a = Abstraction(grid, 4)
    model = build_model(graph, stn, AbstractionView(a, stn.envelope()), get_encoding("boxes")())
    assert model.inputs["sph"].hi == 2
    off = stn.offsets()
    values, _ = a.export()
    for p in range(graph.n_poses):
        union = {tuple(v) for s in singles for v in s.touched(p).tolist()}
        assert union == {tuple(v) for v in stn.touched(p).tolist()}
        expect = any(values[v] for v in union)
        hit = False
        for sph in range(3):
            env = {"pose": np.int64(p), "sph": np.int64(sph), "ox": off[:, 0], "oy": off[:, 1], "oz": off[:, 2]}
            hit |= bool(np.asarray(evaluate(model.defines["hit"], env, model)).any())
        assert hit == expect, f"pose {p}"


def test_pose_inflation_is_the_largest_half_bound_of_each_poses_edges():
    """body.pose_inflation (sorted edges, one reduceat) equals the per-edge maximum.at it replaced, on random
    graphs with repeated edges, loops and poses without edges."""
    from voxcegar.core.body import pose_inflation
    rng = np.random.default_rng(0)
    for P, E in [(10, 30), (500, 499), (50, 200), (7, 1)]:
        e = rng.integers(0, P, size=(E, 2))
        half = rng.uniform(0.0, 1.0, size=(13, E))
        want = np.zeros((13, P))
        for col in (0, 1):
            np.maximum.at(want.T, e[:, col], half.T)
        np.testing.assert_array_equal(pose_inflation(half, [tuple(x) for x in e], P), want)
    assert pose_inflation(np.zeros((3, 0)), [], 4).shape == (3, 4)
