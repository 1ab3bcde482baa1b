"""Exact contact: the closed-form segment-to-box distance, the first contact, the exact sphere rows,
motion refinement of the pose graph, and the contact the report shows."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from conftest import cli, EXAMPLES
from voxcegar.core.contact import first_contact, first_contact_t, segment_box_distance
from voxcegar.core.geometry import Stencil
from voxcegar.core.motion import build_pose_graph

coord = st.floats(-2, 2, allow_nan=False, allow_infinity=False)


def _golden_min(fun, lo=0.0, hi=1.0, iters=200):
    """Minimum of a convex function on [lo, hi] by golden-section search (independent of the closed form)."""
    g = (5 ** 0.5 - 1) / 2
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    for _ in range(iters):
        if fun(c) < fun(d):
            b = d
        else:
            a = c
        c, d = b - g * (b - a), a + g * (b - a)
    return min(fun(lo), fun(hi), fun(0.5 * (a + b)))


def _dist(p, lo, hi):
    return float(np.linalg.norm(np.maximum(0, np.maximum(lo - p, p - hi))))


@settings(max_examples=300, deadline=None)
@given(st.lists(coord, min_size=3, max_size=3), st.lists(coord, min_size=3, max_size=3),
       st.lists(coord, min_size=3, max_size=3), st.lists(st.floats(0, 1), min_size=3, max_size=3),
       st.booleans())
def test_segment_box_distance_equals_a_convex_search(a, b, lo, size, static):
    a, lo = np.array(a), np.array(lo)
    b = a.copy() if static else np.array(b)
    hi = lo + np.array(size)
    d, t = segment_box_distance(a, b, lo[None], hi[None])
    ref = _golden_min(lambda s: _dist(a + s * (b - a), lo, hi))
    assert abs(d[0] - ref) <= 1e-9
    assert abs(_dist(a + t[0] * (b - a), lo, hi) - d[0]) <= 1e-12  # t is where the minimum is


def test_segment_box_distance_on_faces_edges_and_corners():
    lo, hi = np.zeros((1, 3)), np.ones((1, 3))
    cases = [([-1, 0.5, 0.5], [-0.5, 0.5, 0.5], 0.5),                # towards a face
             ([2, 2, 0.5], [3, 2, 0.5], 2 ** 0.5),                   # along an edge's outside
             ([2, 2, 2], [2, 2, 2], 3 ** 0.5),                      # a point off a corner
             ([-1, 0.5, 0.5], [2, 0.5, 0.5], 0.0),                   # through the box
             ([-1, -1, 1.5], [2, 2, 1.5], 0.5)]                      # across above the top face
    for a, b, want in cases:
        assert segment_box_distance(a, b, lo, hi)[0][0] == pytest.approx(want, abs=1e-12)


def test_first_contact_is_where_the_distance_reaches_the_radius():
    lo, hi = np.zeros((1, 3)), np.ones((1, 3))
    t, dmin = first_contact_t([-2, 0.5, 0.5], [2, 0.5, 0.5], lo, hi, 0.5)
    assert t[0] == pytest.approx((2 - 0.5) / 4, abs=1e-12) and dmin[0] == 0.0
    t, _ = first_contact_t([-2, 0.5, 0.5], [2, 0.5, 0.5], lo, hi, 0.0)  # touching counts: closed boxes
    assert t[0] == pytest.approx(0.5, abs=1e-12)
    t, _ = first_contact_t([-2, 2.5, 0.5], [2, 2.5, 0.5], lo, hi, 1.0)  # passes 1.5 away
    assert np.isnan(t[0])


def test_first_contact_of_a_run_names_the_step_the_fraction_and_the_voxel():
    occ = np.zeros((4, 4, 4), dtype=bool)
    occ[2, 1, 1] = True                          # the box [2, 3] x [1, 2] x [1, 2] (voxel size 1)
    run = np.array([[0.5, 1.5, 1.5], [1.0, 1.5, 1.5], [2.0, 1.5, 1.5]])
    c = first_contact(run, [((0, 0, 0), 0.25)], 0.0, occ, np.zeros(3), 1.0)
    assert c.step == 2 and c.voxel == (2, 1, 1)
    assert c.fraction == pytest.approx(0.75, abs=1e-10)       # x = 1.75 = 2 - 0.25 (up to FLOAT_TOL)
    assert c.position == pytest.approx([1.75, 1.5, 1.5])
    assert c.penetration == pytest.approx(0.25) and c.distance == pytest.approx(-0.25)
    # an offset sphere touches first; its centre is reported
    c = first_contact(run, [((0, 0, 0), 0.25), ((0.5, 0, 0), 0.1)], 0.0, occ, np.zeros(3), 1.0)
    assert c.sphere == 1 and c.step == 2 and c.position[0] == pytest.approx(1.9)
    # a clearance makes contact earlier
    c = first_contact(run, [((0, 0, 0), 0.25)], 0.3, occ, np.zeros(3), 1.0)
    assert c.step == 2 and c.position[0] == pytest.approx(2 - 0.55) and c.fraction == pytest.approx(0.45)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_exact_rows_touch_exactly_the_voxels_within_the_inflated_radius(seed):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-0.2, 1.2, size=(5, 3))
    infl = rng.uniform(0, 0.05, size=5)
    st_ = Stencil.build(pos, np.zeros(3), 1 / 16, 16, [((0.0, 0.0, 0.0), float(rng.uniform(0.01, 0.2)))], infl)
    st_.make_exact([(0, p) for p in range(5)])
    for p in range(5):
        got = {tuple(v) for v in st_.touched(p).tolist()}
        rho = st_.rho[0, p] / 16
        for v in np.ndindex(16, 16, 16):
            lo = np.array(v) / 16
            d = _dist(pos[p], lo, lo + 1 / 16)
            if d <= rho * (1 - 1e-9):
                assert v in got
            elif d > rho * (1 + 1e-8):
                assert v not in got


def test_split_around_halves_the_inflation_and_keeps_ids():
    g = build_pose_graph([("a", np.array([[0, 0, 0], [1, 0, 0.0]])), ("b", np.array([[1, 0, 0], [1, 1, 0.0]]))],
                         "a", {"a": ["b"], "b": []}, 0.25)
    before = g.positions.copy()
    h = g.inflation()
    new = g.split_around(4)                      # the pose where a ends
    assert np.array_equal(g.positions[: len(before)], before)
    assert len(new) == 2 and g.inflation()[4] == pytest.approx(h[4] / 2)
    # the run still visits the same points, now through the midpoints
    p, seen = g.start, [g.start]
    while g.successors[p] != (p,):
        p = g.successors[p][0]
        seen.append(p)
    assert np.allclose(g.positions[seen[-1]], [1, 1, 0])
    assert np.max(np.linalg.norm(np.diff(g.positions[seen], axis=0), axis=1)) <= 0.25 + 1e-12


def test_the_example_contact_is_real_and_located(tmp_path):
    """The README's example: the reported contact is a real one, on the step it names."""
    p = cli("verify", EXAMPLES / "pick_and_place" / "collision.toml", "--base", 4, "--max", 128, "--json",
            tmp_path / "r.json")
    assert p.returncode == 1, p.stderr
    r = json.loads((tmp_path / "r.json").read_text())
    c = r["counterexample"]
    k = c["contact"]
    lo, hi = (np.array(v) for v in c["voxel"]["box"])
    assert _dist(np.array(k["position"]), lo, hi) <= 0.04 + 1e-6           # the 4 cm gripper touches it
    steps = {s["pose"]: np.array(s["position"]) for s in c["steps"]}
    a, b = steps[k["from_pose"]], steps[k["to_pose"]]
    assert np.allclose(a + k["fraction"] * (b - a), k["position"], atol=2e-6)  # on the named step
    assert k["penetration"] >= 0 and k["segment"] == "to_place_large"
    assert "first contact on segment 'to_place_large'" in p.stdout
    assert r["clearance"] == 0.0


def _scene(tmp_path, body):
    f = tmp_path / "s.toml"
    f.write_text(textwrap.dedent(body))
    return f


BLOCK = """
    [environment]
    boxes = [{min = [0.5, 0.503, 0.5], max = [0.6, 0.6, 0.6]}]
    bounds = {min = [0, 0, 0], size = 1.0}
    resolution = 64
"""


@pytest.mark.slow  # about 15 s per backend
@pytest.mark.parametrize("backend", ["explicit", "bmc", "nusmv"])
def test_review_cases(tmp_path, backend):
    """The review's near misses are SAFE, the tangent is UNSAFE, on every backend."""
    from conftest import require_backend
    require_backend(backend)
    static = _scene(tmp_path, BLOCK + """
        [robot]
        radius = 0.05
        [motion]
        step = 0.01
        [[motion.segment]]
        name = "stay"
        waypoints = [[0.39, 0.55, 0.55], [0.39, 0.55, 0.55]]   # 1 cm from the x face
    """)
    assert cli("verify", static, "--backend", backend, "--base", 2, "--quiet").returncode == 0
    for gap in (0.003, 0.005):   # beside the face y = 0.5 (Max-64 voxels start there)
        y = 0.5 - 0.05 - gap
        f = _scene(tmp_path, BLOCK + f"""
            [robot]
            radius = 0.05
            [motion]
            step = 0.01
            [[motion.segment]]
            name = "pass"
            waypoints = [[0.2, {y}, 0.55], [0.9, {y}, 0.55]]
        """)
        assert cli("verify", f, "--backend", backend, "--base", 2, "--quiet").returncode == 0, gap
        # a clearance larger than the gap is violated; smaller is kept
        f.write_text(f.read_text().replace("radius = 0.05", f"radius = 0.05\nclearance = {gap + 0.001}"))
        assert cli("verify", f, "--backend", backend, "--base", 2, "--quiet").returncode == 1, gap
    long_step = _scene(tmp_path, BLOCK + """
        [robot]
        radius = 0.05
        [motion]
        step = 10
        [[motion.segment]]
        name = "pass"
        waypoints = [[0.1, 0.45 - 0.05, 0.55], [0.9, 0.45 - 0.05, 0.55]]
    """.replace("0.45 - 0.05", "0.4"))
    assert cli("verify", long_step, "--backend", backend, "--base", 2, "--quiet").returncode == 0


@pytest.mark.parametrize("seed", range(6))
def test_tree_searches_give_the_dense_minimum_number_for_number(seed):
    """nearest_boxes and least_within (k-d tree of the voxel centres, only near pairs measured) are the dense
    (points x voxels) minimum: the same distances, the same first voxel at the least one, ties included."""
    from voxcegar.core.contact import least_within, nearest_boxes, point_box_distance
    rng = np.random.default_rng(seed)
    vs = 0.00625
    vox = np.unique(rng.integers(0, 12, size=(300, 3)), axis=0)
    lo = np.array([0.1, -0.2, 0.3]) + vox * vs
    # points inside, on faces and corners (ties between voxels), and far out
    p = np.concatenate([rng.uniform(-0.02, 0.1, size=(60, 3)) + lo.min(axis=0), lo[:10], lo[10:20] + [vs / 2, 0, 0],
                        [lo.min(axis=0) - 0.3]])
    d = point_box_distance(p[:, None, :], lo[None], lo[None] + vs)                     # (k, n) the dense way
    got_d, got_j = nearest_boxes(p, lo, vs)
    np.testing.assert_array_equal(got_d, d.min(axis=1))
    np.testing.assert_array_equal(got_j, np.argmin(d, axis=1))
    r = rng.uniform(0.0, 0.02, size=len(p))
    off = rng.uniform(0.0, 0.01, size=len(p))
    reach = rng.uniform(0.0, 0.03, size=len(p))
    v = d - off[:, None]
    per_point = least_within(p, reach, lo, vs, off)
    near = d.min(axis=1) <= reach
    np.testing.assert_array_equal(per_point[near], v.min(axis=1)[near])
    assert np.all(per_point[~near] >= v.min(axis=1)[~near])
    per_box = least_within(p, r + 0.01, lo, vs, off, per_box=True)
    attained = np.argmin(v, axis=0)
    ok = d[attained, np.arange(len(lo))] <= (r + 0.01)[attained]                # the best point is within reach
    np.testing.assert_array_equal(per_box[ok], v.min(axis=0)[ok])
    assert np.all(per_box >= v.min(axis=0))


def test_arm_step_margin_is_the_least_over_every_sphere_and_solid_voxel():
    """ArmBody.step_margin (bounds first, then only the spheres that can be least) equals the brute force over
    every cover sphere, both ends of the step and every SOLID voxel of the grid, on steps near the cell."""
    from pathlib import Path
    from conftest import need
    from voxcegar.core.contact import point_box_distance
    from voxcegar.core.loop import load_problem
    need("yourdfpy")
    need("trimesh")
    pr = load_problem(Path(__file__).resolve().parents[1] / "examples" / "ur5_cell" / "collision.toml", 32)
    body, g, cfg = pr.body, pr.grid, pr.graph.configs
    solid = g.translate + np.argwhere(g.occupancy) * g.voxel_size
    edges = pr.graph.edges()
    margins = []
    for a, b in edges[:: max(1, len(edges) // 40)]:
        got, voxel = body.step_margin(cfg[a], cfg[b], 0.0, g.occupancy, g.translate, g.voxel_size)
        half = 0.5 * body.step_bounds(cfg[a][None], cfg[b][None])[:, 0]
        ends = [point_box_distance(body.centres(c[None])[:, 0, None, :], solid[None], solid[None] + g.voxel_size)
                for c in (cfg[a], cfg[b])]
        want = (np.minimum(ends[0].min(axis=1), ends[1].min(axis=1)) - body.radii - half).min()
        if want < g.voxel_size:  # the step's windows hold the nearest voxel (farther, a window's own is least)
            assert got == want
            margins.append(got)
    assert len(margins) > 5 and min(margins) < 0.005
