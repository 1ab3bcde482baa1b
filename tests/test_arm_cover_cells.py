"""The splittable sphere cover of core/robot/cells.py contains every point of the shape it covers.

Checked against point samplers written here from the shapes' own definitions (core/robot/urdf.py Shape: a box
is its full edge lengths centred on the shape frame, a cylinder (radius, length) along the local z, centred, a
sphere its radius about the origin, a mesh its triangles), not from the cover's own reasoning: volume, faces,
edges, corners, cylinder rims, cap discs and axis, mesh vertices, edges and faces (and, for closed convex
meshes, their inside). Then the same after random cells are split, and through ArmBody on the example UR5, where
the points are carried into the world with link_transforms and must lie in that link's cover spheres.
"""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from voxcegar.core.robot.cells import cell_sphere, initial_cells, split
from voxcegar.core.robot.urdf import Shape, pose_matrix

UR5 = pathlib.Path(__file__).resolve().parents[1] / "examples" / "ur5_cell" / "ur5.urdf"
TOL = 1e-12


# ------------------------------------------------------------------ independent point samplers (shape frame)

def box_points(size, rng, n=400) -> np.ndarray:
    """Volume, faces, edges and the 8 corners of the box of full edges ``size`` centred on the origin."""
    h = 0.5 * np.asarray(size, float)
    vol = rng.uniform(-h, h, (n, 3))
    faces = rng.uniform(-h, h, (n, 3))
    ax = rng.integers(0, 3, n)
    faces[np.arange(n), ax] = rng.choice([-1.0, 1.0], n) * h[ax]
    edges = rng.uniform(-h, h, (n, 3))
    free = rng.integers(0, 3, n)
    for k in range(n):
        for a in range(3):
            if a != free[k]:
                edges[k, a] = rng.choice([-1.0, 1.0]) * h[a]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float) * h
    # the midpoints of faces and edges, exactly
    mids = []
    for a in range(3):
        for s in (-1.0, 1.0):
            p = np.zeros(3)
            p[a] = s * h[a]
            mids.append(p)
            for b in range(3):
                if b != a:
                    for t in (-1.0, 1.0):
                        q = p.copy()
                        q[b] = t * h[b]
                        mids.append(q)
    return np.concatenate([vol, faces, edges, corners, np.array(mids), [np.zeros(3)]])


def cylinder_points(radius, length, rng, n=400) -> np.ndarray:
    """Volume, side wall, cap discs, the two rims (incl. the 4 axis-aligned rim points), the axis."""
    r, hz = float(radius), 0.5 * float(length)
    th = rng.uniform(0, 2 * np.pi, n)
    rr = r * np.sqrt(rng.uniform(0, 1, n))
    z = rng.uniform(-hz, hz, n)
    vol = np.stack([rr * np.cos(th), rr * np.sin(th), z], axis=1)
    wall = np.stack([r * np.cos(th), r * np.sin(th), z], axis=1)
    caps = np.stack([rr * np.cos(th), rr * np.sin(th), rng.choice([-hz, hz], n)], axis=1)
    rims = np.stack([r * np.cos(th), r * np.sin(th), rng.choice([-hz, hz], n)], axis=1)
    ang = np.arange(16) * (np.pi / 8)
    exact_rims = np.array([[r * c, r * s, zz] for c, s in zip(np.cos(ang), np.sin(ang), strict=True)
                           for zz in (-hz, hz)])
    exact_rims[np.abs(exact_rims) < 1e-15] = 0.0
    axis = np.stack([np.zeros(n), np.zeros(n), z], axis=1)
    return np.concatenate([vol, wall, caps, rims, exact_rims, axis, [[0, 0, -hz], [0, 0, hz]]])


def sphere_points(radius, rng, n=400) -> np.ndarray:
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return np.concatenate([u * radius, u * radius * rng.uniform(0, 1, (n, 1)) ** (1 / 3),
                           radius * np.vstack([np.eye(3), -np.eye(3)]), [np.zeros(3)]])


def triangle_points(v, f, rng, n_per=8) -> np.ndarray:
    """Vertices, points on edges and inside every triangle."""
    tri = v[f]                                                       # (F, 3, 3)
    a, b = rng.uniform(0, 1, (2, len(tri), n_per))
    flip = a + b > 1
    a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
    inside = tri[:, None, 0] + a[..., None] * (tri[:, None, 1] - tri[:, None, 0]) \
        + b[..., None] * (tri[:, None, 2] - tri[:, None, 0])
    t = rng.uniform(0, 1, (len(tri), n_per, 1))
    edges = [tri[:, None, i] + t * (tri[:, None, (i + 1) % 3] - tri[:, None, i]) for i in range(3)]
    return np.concatenate([tri.reshape(-1, 3), inside.reshape(-1, 3)] + [e.reshape(-1, 3) for e in edges])


def convex_inside_points(v, rng, n=400) -> np.ndarray:
    """Convex combinations of the vertices: inside a convex closed mesh."""
    w = rng.dirichlet(np.full(len(v), 0.3), n)
    centre = v.mean(axis=0)
    return np.concatenate([w @ v, centre + rng.uniform(0, 1, (n, 1)) * (v[rng.integers(0, len(v), n)] - centre)])


def shape_points(shape: Shape, rng) -> np.ndarray:
    if shape.kind == "box":
        return box_points(shape.size, rng)
    if shape.kind == "cylinder":
        return cylinder_points(*shape.size, rng)
    if shape.kind == "sphere":
        return sphere_points(shape.size[0], rng)
    v, f = np.asarray(shape.vertices, float), np.asarray(shape.faces)
    return np.concatenate([triangle_points(v, f, rng), convex_inside_points(v, rng)])


# ------------------------------------------------------------------ helpers

def spheres_of(shape, cells) -> tuple[np.ndarray, np.ndarray]:
    cs = [cell_sphere(shape, lo, hi) for lo, hi in cells]
    return np.array([c for c, _ in cs]).reshape(-1, 3), np.array([r for _, r in cs])


def uncovered(points, centres, radii) -> np.ndarray:
    """The points outside every sphere (beyond radius + TOL)."""
    d = np.linalg.norm(points[:, None, :] - centres[None], axis=2) - radii[None]
    return points[d.min(axis=1) > TOL]


def assert_covered(shape, cells, points):
    c, r = spheres_of(shape, cells)
    assert len(c), f"{shape.kind}: no cells at all"
    out = uncovered(points, c, r)
    assert not len(out), f"{shape.kind} {shape.size}: {len(out)} points outside every cover sphere, e.g. {out[:3]}"


def icosphere(subdivisions=1, radius=0.05):
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def mesh_box(extents):
    import trimesh
    m = trimesh.creation.box(extents=extents)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


SHAPES = [
    Shape("box", "l", np.eye(4), (0.08, 0.08, 0.02)),
    Shape("box", "l", np.eye(4), (0.01, 0.02, 0.06)),          # a finger
    Shape("box", "l", np.eye(4), (0.3, 0.05, 0.011)),
    Shape("box", "l", np.eye(4), (0.2, 0.0, 0.1)),             # flat: zero thickness
    Shape("cylinder", "l", np.eye(4), (0.06, 0.38)),           # the upper arm tube
    Shape("cylinder", "l", np.eye(4), (0.061, 0.138)),
    Shape("cylinder", "l", np.eye(4), (0.2, 0.02)),            # a wide disc
    Shape("cylinder", "l", np.eye(4), (0.045, 0.0)),           # a flat disc
    Shape("sphere", "l", np.eye(4), (0.07,)),
]


def _meshes():
    v, f = icosphere(1, 0.05)
    yield Shape("mesh", "l", np.eye(4), (), v, f)
    v, f = icosphere(2, 0.06)
    yield Shape("mesh", "l", np.eye(4), (), v + [0.3, -0.1, 0.05], f)   # off the origin
    v, f = mesh_box((0.1, 0.04, 0.2))
    yield Shape("mesh", "l", np.eye(4), (), v, f)


def all_shapes():
    return SHAPES + list(_meshes())


def _ids(shapes):
    return [f"{s.kind}{tuple(round(x, 3) for x in s.size)}{i}" for i, s in enumerate(shapes)]


# ------------------------------------------------------------------ initial cover

@pytest.mark.parametrize("max_radius", [0.2, 0.05, 0.013])
@pytest.mark.parametrize("shape", all_shapes(), ids=_ids(all_shapes()))
def test_initial_cells_cover_every_point(shape, max_radius):
    rng = np.random.default_rng(7)
    cells = initial_cells(shape, max_radius)
    assert_covered(shape, cells, shape_points(shape, rng))
    c, r = spheres_of(shape, cells)
    if shape.kind != "sphere":
        # each sphere is at most max_radius unless its cell cannot be split any more
        big = [k for k, (lo, hi) in enumerate(cells) if r[k] > max_radius and split(shape, lo, hi)]
        assert not big, f"{len(big)} spheres above max_radius {max_radius} that could still be split"


def test_open_mesh_surface_is_covered():
    """A mesh that bounds no solid (half an icosphere): its triangles are covered."""
    v, f = icosphere(2, 0.1)
    keep = v[f].mean(axis=1)[:, 2] > 0
    shape = Shape("mesh", "l", np.eye(4), (), v, f[keep])
    rng = np.random.default_rng(3)
    for r in (0.1, 0.03):
        assert_covered(shape, initial_cells(shape, r), triangle_points(v, f[keep], rng))


# ------------------------------------------------------------------ after splitting

def _split_at_random(shape, cells, rng, rounds, check=None):
    """Replace a random cell by its split children ``rounds`` times; ``check(parent, kids)`` on each split."""
    for _ in range(rounds):
        k = int(rng.integers(0, len(cells)))
        lo, hi = cells[k]
        kids = split(shape, lo, hi)
        if shape.kind == "sphere":
            assert kids == [], "a sphere shape's cover is exact: never split"
            continue
        for a, b in kids:
            assert np.all(a >= lo) and np.all(b <= hi), "a child leaves its parent's cell"
        if kids and check is not None:
            check((lo, hi), kids)
        if kids:
            cells[k:k + 1] = kids
    return cells


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("shape", all_shapes(), ids=_ids(all_shapes()))
def test_random_splits_keep_the_cover(shape, seed):
    rng = np.random.default_rng(100 + seed)
    pts = shape_points(shape, rng)
    cells = _split_at_random(shape, initial_cells(shape, 0.1), rng, 40)
    assert_covered(shape, cells, pts)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("shape", all_shapes(), ids=_ids(all_shapes()))
def test_split_children_spheres_are_smaller(shape, seed):
    """Every split child has a smaller sphere than its parent (cells.py: a touching sphere "is replaced by two
    smaller ones"), cylinder slabs spanning the whole cross-section included (see also the test below)."""
    rng = np.random.default_rng(200 + seed)

    def check(parent, kids):
        r = cell_sphere(shape, *parent)[1]
        for a, b in kids:
            assert cell_sphere(shape, a, b)[1] < r, (f"{shape.kind} {shape.size}: split of {parent} gives a child "
                                                     f"{(a, b)} whose sphere is not smaller than {r}")

    _split_at_random(shape, [c for c in initial_cells(shape, 0.1)], rng, 40, check)


@pytest.mark.parametrize("radius,length", [(0.045, 0.0), (0.045, 0.03), (0.06, 0.05), (0.06, 0.38)])
def test_split_of_a_whole_cylinder_slab_gives_smaller_spheres(radius, length):
    """A whole-cross-section slab shorter than r may not be cut along z; its halves across x or y have larger
    spheres (0.5 sqrt(5 r^2 + dz^2) > sqrt(r^2 + dz^2/4)): split must give smaller ones (its quarters)."""
    shape = Shape("cylinder", "l", np.eye(4), (radius, length))
    lo, hi = np.array([-radius, -radius, -0.5 * length]), np.array([radius, radius, 0.5 * length])
    cells = [(lo, hi)]
    while hi[2] - lo[2] >= radius:   # halve along z (the way split does first) down to a slab at most r long
        cells = split(shape, lo, hi)
        lo, hi = cells[0]
    parent = cell_sphere(shape, lo, hi)[1]
    kids = split(shape, lo, hi)
    assert kids
    worst = max(cell_sphere(shape, a, b)[1] for a, b in kids)
    assert worst < parent, f"slab {lo} .. {hi}: sphere {parent:.5f} split into children of radius {worst:.5f}"


def test_deep_splitting_down_to_the_floor_keeps_the_cover():
    """Split every cell near one corner / rim again and again: the cover stays whole."""
    rng = np.random.default_rng(11)
    for shape in (Shape("box", "l", np.eye(4), (0.05, 0.03, 0.02)), Shape("cylinder", "l", np.eye(4), (0.03, 0.05)),
                  next(iter(_meshes()))):
        pts = shape_points(shape, rng)
        cells = initial_cells(shape, 0.05)
        corner = np.array([1.0, 1.0, 1.0]) * 0.5 * np.array([0.05, 0.03, 0.02])
        for _ in range(12):
            new = []
            for lo, hi in cells:
                near = np.linalg.norm(np.clip(corner, lo, hi) - corner) < 0.01
                kids = split(shape, lo, hi) if near else []
                new += kids if kids else [(lo, hi)]
            cells = new
        assert_covered(shape, cells, pts)


# ------------------------------------------------------------------ through ArmBody on the UR5

def _world(T, shape, p):
    """Shape-frame points -> world, through the shape's origin in the link frame and the link's frame T."""
    o = np.asarray(shape.origin, float)
    link = p @ o[:3, :3].T + o[:3, 3]
    return link @ T[:3, :3].T + T[:3, 3]


def _arm_body():
    from voxcegar.core.robot.body import ArmBody, Part
    from voxcegar.core.robot.urdf import load_arm
    arm = load_arm(UR5, mount_translate=(0.8, 0.8, 0.3), mount_rpy=(0.1, -0.2, 0.7), source="ur5.urdf")
    return arm, ArmBody(arm, [Part(link, link, arm.shapes_of(link)) for link in arm.links])


def _check_body(arm, body, qs, rng):
    from voxcegar.core.robot.kinematics import link_transforms
    frames = link_transforms(arm, qs)
    centres = body.centres(qs)                                        # (S, n, 3)
    assert centres.shape == (len(body.radii), len(qs), 3)
    for pi, part in enumerate(body.parts):
        mine = np.flatnonzero(body.sphere_part == pi)
        assert len(mine), f"link {part.link}: no cover sphere"
        for shape in part.shapes:
            local = shape_points(shape, rng)
            for n in range(len(qs)):
                w = _world(frames[part.link][n], shape, local)
                out = uncovered(w, centres[mine, n], body.radii[mine])
                assert not len(out), (f"link {part.link}, {shape.kind} {shape.size}, q = {qs[n].tolist()}: "
                                      f"{len(out)} points outside the link's cover, e.g. {out[:2].tolist()}")


def test_arm_body_covers_every_link_in_random_configurations():
    arm, body = _arm_body()
    assert set(arm.links) >= {"base_link", "shoulder_link", "upper_arm_link", "forearm_link", "gripper_link"}
    rng = np.random.default_rng(5)
    qs = rng.uniform(np.maximum(arm.lower, -np.pi), np.minimum(arm.upper, np.pi), (6, arm.dof))
    qs[0] = 0.0
    _check_body(arm, body, qs, rng)


def test_arm_body_cover_after_refining_spheres():
    arm, body = _arm_body()
    rng = np.random.default_rng(9)
    before = body.n_spheres
    splits = 0
    for _ in range(60):
        s = int(rng.integers(0, body.n_spheres))
        part = int(body.sphere_part[s])
        n_part = int((body.sphere_part == part).sum())
        if body.refine_sphere(s):
            splits += 1
            # the part gained at most three spheres (one cell replaced by its halves, or a slab's quarters)
            assert n_part < (body.sphere_part == part).sum() + 1 <= n_part + 4
            assert len(body.radii) == len(body.sphere_part) == len(body.local)
    assert splits > 20 and body.cover_refinements == splits and body.n_spheres >= before
    qs = rng.uniform(np.maximum(arm.lower, -np.pi), np.minimum(arm.upper, np.pi), (4, arm.dof))
    _check_body(arm, body, qs, rng)


def test_arm_body_shape_origin_with_rotation_is_respected():
    """A link whose shape has an rpy origin (a cylinder across the link): the cover follows the rotation."""
    from voxcegar.core.robot.body import ArmBody, Part
    from voxcegar.core.robot.urdf import load_arm
    arm = load_arm(UR5, source="ur5.urdf")
    sh = Shape("cylinder", "forearm_link", pose_matrix((0.05, -0.02, 0.2), (0.3, 1.1, -0.4)), (0.03, 0.25))
    body = ArmBody(arm, [Part("odd", "forearm_link", [sh])], cover_radius=0.02)
    rng = np.random.default_rng(1)
    qs = rng.uniform(-2, 2, (3, arm.dof))
    _check_body(arm, body, qs, rng)
