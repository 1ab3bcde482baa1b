"""Property tests of the OR-pyramid and the partial octree."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from voxcegar.core.abstraction import Abstraction, Leaf
from voxcegar.core.grid import GridError, VoxelGrid


@st.composite
def grids_and_refinements(draw):
    max_res = draw(st.sampled_from([2, 4, 8, 16]))
    base_res = draw(st.sampled_from([r for r in (1, 2, 4, 8, 16) if r <= max_res]))
    density = draw(st.floats(0.0, 0.3))
    seed = draw(st.integers(0, 2**31 - 1))
    occ = np.random.default_rng(seed).random((max_res,) * 3) < density
    grid = VoxelGrid(occ, np.zeros(3), 1.0)
    picks = draw(st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 10**6), st.integers(0, 10**6)),
                          max_size=12))
    return grid, base_res, picks


def _apply(a: Abstraction, picks):
    """Refine the leaves containing pseudo-random Max voxels (skipping ones at Max)."""
    m = a.max_res
    for x, y, z in picks:
        leaf = a.leaf_of((x % m, y % m, z % m))
        if leaf.res < m:
            a.refine(leaf)


def _all_leaves(a: Abstraction):
    return [Leaf(r, tuple(map(int, i))) for r, idx in a.leaves_by_level() for i in idx]


@settings(max_examples=60, deadline=None)
@given(grids_and_refinements())
def test_leaf_solid_iff_a_max_voxel_inside_is_solid(case):
    grid, base, picks = case
    a = Abstraction(grid, base)
    _apply(a, picks)
    for leaf in _all_leaves(a):
        s = a.max_res // leaf.res
        i, j, k = (v * s for v in leaf.index)
        assert a.value(leaf) == bool(grid.occupancy[i:i + s, j:j + s, k:k + s].any())


@settings(max_examples=60, deadline=None)
@given(grids_and_refinements())
def test_leaves_partition_the_cube(case):
    grid, base, picks = case
    a = Abstraction(grid, base)
    _apply(a, picks)
    m = a.max_res
    cover = np.zeros((m,) * 3, dtype=np.int64)
    for leaf in _all_leaves(a):
        s = m // leaf.res
        i, j, k = (v * s for v in leaf.index)
        cover[i:i + s, j:j + s, k:k + s] += 1
        assert a.is_leaf(leaf)
    assert (cover == 1).all()
    assert len(_all_leaves(a)) == a.n_leaves == sum(a.counts().values())
    # the point query agrees with the enumeration
    values, res = a.export()
    every = np.argwhere(np.ones((m,) * 3, dtype=bool))
    assert (a.leaf_res_of(every) == res.ravel()).all()
    assert (a.leaf_values_at(every) == values.ravel()).all()


@settings(max_examples=60, deadline=None)
@given(grids_and_refinements())
def test_every_max_collision_is_a_collision_of_the_abstraction(case):
    grid, base, picks = case
    a = Abstraction(grid, base)
    _apply(a, picks)
    values, _ = a.export()
    assert not (grid.occupancy & ~values).any()  # over-approximation: SOLID at Max => SOLID abstractly


def test_refine_gives_children_with_pyramid_values():
    occ = np.zeros((8, 8, 8), dtype=bool)
    occ[5, 1, 6] = True
    a = Abstraction(VoxelGrid(occ, np.zeros(3), 1.0), 2)
    leaf = a.leaf_of((5, 1, 6))
    assert leaf == Leaf(2, (1, 0, 1)) and a.value(leaf)
    kids = a.refine(leaf)
    assert len(kids) == 8 and sum(a.value(k) for k in kids) == 1
    assert a.leaf_of((5, 1, 6)) == Leaf(4, (2, 0, 3))
    with pytest.raises(ValueError):
        a.refine(leaf)  # no longer a leaf
    a.refine(Leaf(4, (2, 0, 3)))
    with pytest.raises(ValueError):
        a.refine(Leaf(8, (5, 1, 6)))  # at Max-resolution


def test_base_must_be_a_power_of_two_not_above_max():
    g = VoxelGrid(np.zeros((8, 8, 8), dtype=bool), np.zeros(3), 1.0)
    for bad in (3, 16, 0):
        with pytest.raises(GridError):
            Abstraction(g, bad)


@pytest.mark.parametrize("perm", [(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)])
@pytest.mark.parametrize("factor", [2, 4, 8])
def test_or_pool_of_any_view_is_the_any_over_each_block(perm, factor):
    """or_pool of a permuted view (binvox grids are x-z-y views) or a contiguous cube: a coarse voxel is SOLID
    iff a voxel in its block is, by numpy's reshape-and-any."""
    from voxcegar.core.grid import or_pool
    occ = (np.random.default_rng(factor).random((32, 32, 32)) < 0.01).transpose(perm)
    m = 32 // factor
    want = occ.reshape(m, factor, m, factor, m, factor).any(axis=(1, 3, 5))
    got = or_pool(occ, factor)
    assert got.shape == want.shape and (got == want).all()
