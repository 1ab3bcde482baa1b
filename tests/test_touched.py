"""The touched lists kept up to date between checks are the lists computed from scratch, and both are what a
brute force over every leaf of the abstraction says (core/touched.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from voxcegar.core.abstraction import Abstraction, Leaf
from voxcegar.core.geometry import exact_limit
from voxcegar.core.loop import load_problem
from voxcegar.core.touched import TouchedRows, touched_rows

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "pick_and_place" / "collision.toml"


def brute_force(stencil, a: Abstraction) -> set[tuple[int, int, int, int, int]]:
    """(row, leaf corner x, y, z, side) for every row and SOLID leaf with squared box distance within the
    row's exact limit: every leaf of every level, no box filter."""
    m = a.max_res
    boxes = []
    for r, idx in a.leaves_by_level():
        vals = a.pyramid[r][idx[:, 0], idx[:, 1], idx[:, 2]]
        boxes += [(tuple(i * (m // r)), m // r) for i in idx[vals]]
    lo = np.array([b[0] for b in boxes], dtype=float).reshape(-1, 3)
    size = np.array([b[1] for b in boxes], dtype=float)
    c = stencil.centre.reshape(-1, 3)
    lim = exact_limit(stencil.rho.reshape(-1))
    out = set()
    for row in range(len(c)):
        gap = np.maximum(0.0, np.maximum(lo - c[row], c[row] - (lo + size[:, None])))
        for j in np.flatnonzero((gap ** 2).sum(axis=1) <= lim[row]):
            out.add((row, *(int(v) for v in lo[j]), int(size[j])))
    return out


def as_set(a, rows) -> set[tuple[int, int, int, int, int]]:
    first, count, vox, sph = rows
    m, P = a.max_res, len(count)
    out = set()
    res = a.leaf_res_of(vox)
    for pose in np.flatnonzero(count):
        for e in range(first[pose], first[pose] + count[pose]):
            s = m // int(res[e])
            out.add((int(sph[e]) * P + int(pose), *(int(v) // s * s for v in vox[e]), s))
    return out


@pytest.fixture
def problem():
    return load_problem(EXAMPLE, 32)


def test_fresh_lists_are_the_brute_force(problem):
    a = Abstraction(problem.grid, 4)
    rng = np.random.default_rng(1)
    for _ in range(12):  # a partition refined at random SOLID leaves near the motion
        first, count, vox, _ = touched_rows(problem.stencil, a)
        if not len(vox):
            break
        leaf = a.leaf_of(tuple(vox[rng.integers(len(vox))]))
        if leaf.res < a.max_res:
            a.refine(leaf)
    rows = touched_rows(problem.stencil, a)
    assert as_set(a, rows) == brute_force(problem.stencil, a)
    assert len(rows[2]) > 0


def test_updated_lists_equal_fresh_ones_entry_for_entry(problem):
    stencil = problem.stencil.copy()
    a = Abstraction(problem.grid, 4)
    kept = TouchedRows()
    rng = np.random.default_rng(7)
    for step in range(30):
        got = kept.rows(stencil, a)
        want = touched_rows(stencil, a)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
        first, count, vox, _ = want
        if step % 5 == 4:  # a motion refinement: shrink some poses' inflation, add poses between others
            poses = rng.choice(stencil.n_poses, 5, replace=False)
            stencil.set_inflation(poses, np.zeros(len(poses)))
            p = int(rng.integers(stencil.n_poses - 1))
            mid = 0.5 * (stencil.centre[:, p] + stencil.centre[:, p + 1]) * stencil.voxel_size + stencil.translate
            stencil.add_poses(mid[:, None, :], np.zeros((stencil.n_spheres, 1)))
        elif len(vox):  # split one to three SOLID leaves some row touches
            for e in rng.choice(len(vox), min(3, len(vox)), replace=False):
                leaf = a.leaf_of(tuple(vox[e]))
                if leaf.res < a.max_res and a.is_leaf(leaf):
                    a.refine(leaf)
    assert a.refinements > 10
    assert as_set(a, kept.rows(stencil, a)) == brute_force(stencil, a)


def test_a_new_abstraction_starts_from_scratch(problem):
    kept = TouchedRows()
    a = Abstraction(problem.grid, 4)
    kept.rows(problem.stencil, a)
    a.refine(a.leaf_of(tuple(touched_rows(problem.stencil, a)[2][0])))
    b = Abstraction(problem.grid, 4)  # unrefined: the kept lists of `a` must not leak into it
    for g, w in zip(kept.rows(problem.stencil, b), touched_rows(problem.stencil, b), strict=True):
        np.testing.assert_array_equal(g, w)


def test_poses_touching_solid_is_the_exact_test_against_every_solid_voxel(problem):
    from voxcegar.core.touched import poses_touching_solid
    a = Abstraction(problem.grid, 4)
    st = problem.stencil
    solid = np.argwhere(problem.grid.occupancy).astype(float)               # (V, 3) voxel corners
    want = []
    for p in range(st.n_poses):
        c = st.centre[0, p]
        gap = np.maximum(0.0, np.maximum(solid - c, c - (solid + 1.0)))
        if ((gap ** 2).sum(axis=1) <= exact_limit(st.rho[0, p])).any():
            want.append(p)
    got = poses_touching_solid(st, a)
    assert got.tolist() == want
    assert 0 < len(want) < st.n_poses  # the example's motion both touches and clears the cell
    sub = np.arange(0, st.n_poses, 3)
    assert poses_touching_solid(st, a, sub).tolist() == [p for p in want if p % 3 == 0]


def _stencil_from_scratch(problem, body, graph, unresolved):
    """What the loop built after a cover refinement before with_spheres: every sphere's rows anew."""
    from voxcegar.core.geometry import Stencil
    g, cfg = problem.grid, graph.configs
    st = Stencil.from_centres(body.centres(cfg), body.radii, body.inflation(cfg, graph.edges(), graph.n_poses),
                              g.translate, g.voxel_size, g.resolution, problem.stencil.clearance,
                              present=body.present(graph.segment_of, graph.segment_names, graph.successors))
    aside = np.array(sorted(unresolved), dtype=np.int64)
    if len(aside):
        st.set_inflation(aside, np.zeros(len(aside)))
    return st


def test_lists_follow_cover_refinements_entry_for_entry():
    """An arm's cover split (the stencil made by with_spheres, only the new spheres' rows computed): the stencil
    is the one built from scratch, number for number, and the lists kept across it (leaf splits and edits in
    between) are the lists from scratch."""
    from conftest import need
    from voxcegar.core.loop import _rebuild
    need("yourdfpy")
    need("trimesh")
    problem = load_problem(Path(__file__).resolve().parents[1] / "examples" / "ur5_cell" / "collision.toml", 32)
    body, graph, stencil = problem.body.copy(), problem.graph, problem.stencil.copy()
    a = Abstraction(problem.grid, 4)
    kept = TouchedRows()
    rng = np.random.default_rng(3)
    unresolved: dict[int, str] = {}
    derived = 0
    for step in range(8):
        got = kept.rows(stencil, a)
        want = touched_rows(stencil, a)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
        first, count, vox, sph = want
        for e in rng.choice(len(vox), min(2, len(vox)), replace=False) if len(vox) else []:
            leaf = a.leaf_of(tuple(vox[e]))  # leaves split before the cover: followed on the kept rows
            if leaf.res < a.max_res and a.is_leaf(leaf):
                a.refine(leaf)
        if step % 3 == 2:  # poses set aside (as the loop does): an edit of the old stencil, followed first
            aside = rng.choice(stencil.n_poses, 4, replace=False)
            unresolved.update({int(p): "set aside" for p in aside})
            stencil.set_inflation(aside, np.zeros(len(aside)))
        # split the spheres of some entries (those that touch something) and one at random
        split = set(sph[rng.choice(len(sph), min(3, len(sph)), replace=False)].tolist()) if len(sph) else set()
        assert body.refine_spheres(sorted(split | {int(rng.integers(body.n_spheres))})) > 0
        stencil, _ = _rebuild(problem, body, graph, stencil, unresolved, envelope=False)
        derived += stencil.derived is not None
        scratch = _stencil_from_scratch(problem, body, graph, unresolved)
        for f in ("centre", "centre_voxel", "subcell", "threshold", "rho", "gap2"):
            np.testing.assert_array_equal(getattr(stencil, f), getattr(scratch, f), err_msg=f)
        assert (stencil.probe_reach, stencil.radii) == (scratch.probe_reach, scratch.radii)
    assert derived == 8 and a.refinements > 4
    for g, w in zip(kept.rows(stencil, a), touched_rows(stencil, a), strict=True):
        np.testing.assert_array_equal(g, w)
    assert as_set(a, kept.rows(stencil, a)) == brute_force(stencil, a)


def test_solid_leaves_in_a_box_are_every_solid_leaf_meeting_it():
    """solid_leaves_in (which reads only the split parents' part of each level) against every leaf of the
    abstraction, for random refinements of a random 32^3 grid and random boxes."""
    from voxcegar.core.grid import VoxelGrid
    from voxcegar.core.touched import solid_leaves_in
    rng = np.random.default_rng(7)
    for trial in range(6):
        occ = rng.random((32, 32, 32)) < 0.05
        a = Abstraction(VoxelGrid(occ, np.zeros(3), 0.32), 4)
        for _ in range(40 * trial):
            solid = [(r, tuple(int(v) for v in i)) for r, idx in a.leaves_by_level() if r < 32
                     for i in idx if a.pyramid[r][tuple(i)]]
            if not solid:
                break
            a.refine(Leaf(*solid[rng.integers(len(solid))]))
        for _ in range(30):
            lo = rng.integers(0, 32, 3)
            hi = lo + rng.integers(1, 33, 3)
            got_lo, got_side = solid_leaves_in(a, lo, hi)
            got = {(*map(int, c), int(s)) for c, s in zip(got_lo, got_side, strict=True)}
            want = set()
            for r, idx in a.leaves_by_level():
                s = 32 // r
                for i in idx:
                    c = i * s
                    if a.pyramid[r][tuple(i)] and np.all(c < np.minimum(hi, 32)) and np.all(c + s > lo):
                        want.add((*map(int, c), s))
            assert got == want


def test_poses_touching_solid_from_the_lists_is_the_full_test(problem):
    """Given the touched lists, only listed rows are tested (and a listed SOLID voxel settles its pose): the same
    poses as testing every row, at every stage of refinement and for a subset of poses."""
    from voxcegar.core.touched import poses_touching_solid
    a = Abstraction(problem.grid, 4)
    st = problem.stencil
    rng = np.random.default_rng(5)
    for _ in range(10):
        lists = touched_rows(st, a)
        assert poses_touching_solid(st, a, lists=lists).tolist() == poses_touching_solid(st, a).tolist()
        sub = rng.choice(st.n_poses, st.n_poses // 3, replace=False)
        assert (poses_touching_solid(st, a, sub, lists=lists).tolist() == poses_touching_solid(st, a, sub).tolist())
        vox = lists[2]
        for e in rng.choice(len(vox), min(4, len(vox)), replace=False) if len(vox) else []:
            leaf = a.leaf_of(tuple(vox[e]))
            if leaf.res < a.max_res and a.is_leaf(leaf):
                a.refine(leaf)
    assert len(poses_touching_solid(st, a)) > 0


@pytest.mark.parametrize("example", ["pick_and_place/collision.toml", "ur5_cell/collision.toml"])
def test_rows_touching_solid_from_their_leaves_is_the_descent_from_base(example):
    """Started at each row's listed leaves, the descent gives every row the answer of the descent from Base, at
    every stage of refinement (the arm: 26 spheres of several links, many leaves per row)."""
    if example.startswith("ur5"):
        pytest.importorskip("yourdfpy")
    from voxcegar.core.touched import rows_touching_solid, rows_touching_solid_in
    problem = load_problem(EXAMPLE.parents[1] / example, 32)
    a = Abstraction(problem.grid, 4)
    st = problem.stencil
    c, lim = st.centre.reshape(-1, 3), exact_limit(st.rho.reshape(-1))
    rng = np.random.default_rng(7)
    touching = 0
    for _ in range(8):
        first, count, vox, sph = touched_rows(st, a)
        row = sph * st.n_poses + np.repeat(np.arange(len(count)), count)   # an entry's row: sphere * P + pose
        want = rows_touching_solid(c, lim, a)
        got = rows_touching_solid_in(c, lim, a, row, vox, pairs_per_pass=int(rng.integers(50, 5000)))
        np.testing.assert_array_equal(got, want)
        touching += int(want.sum())
        for e in rng.choice(len(vox), min(6, len(vox)), replace=False) if len(vox) else []:
            leaf = a.leaf_of(tuple(vox[e]))
            if leaf.res < a.max_res and a.is_leaf(leaf):
                a.refine(leaf)
    assert touching > 0
