"""Sphere covers of collision shapes: every sampled point of the solid (volume, faces, edges, corners,
mesh vertices) is in some sphere, and the cover reaches no farther beyond the shape than stated."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from conftest import need
from voxcegar.core.robot.cover import cover_excess, cover_link, cover_shape

TOL = 1e-12


@dataclass(frozen=True, eq=False)
class Shape:
    """The fields of voxcegar.core.robot.urdf.Shape (kept local: the covers only read these)."""

    kind: str
    link: str
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))
    size: tuple[float, ...] = ()
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


def _pose(rng) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    T[:3, 3] = rng.uniform(-0.5, 0.5, 3)
    return T


def _box_points(size, rng, n=3000) -> np.ndarray:
    """Shape-frame points: volume, faces, edges and the 8 corners of the box."""
    h = np.asarray(size) / 2
    vol = rng.uniform(-h, h, (n, 3))
    face = rng.uniform(-h, h, (n, 3))
    ax = rng.integers(0, 3, n)
    face[np.arange(n), ax] = np.where(rng.random(n) < 0.5, -1, 1) * h[ax]
    edge = np.where(rng.random((n, 3)) < 0.5, -1, 1) * h
    free = rng.integers(0, 3, n)
    edge[np.arange(n), free] = rng.uniform(-h[free], h[free])
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    return np.concatenate([vol, face, edge, corners])


def _cylinder_points(rho, length, rng, n=3000) -> np.ndarray:
    """Shape-frame points: volume, side, both caps and both rims of the cylinder."""
    phi = rng.uniform(0, 2 * np.pi, (4, n))
    r = rho * np.sqrt(rng.random((2, n)))
    z = rng.uniform(-length / 2, length / 2, (2, n))
    end = np.where(rng.random((2, n)) < 0.5, -1, 1) * length / 2
    vol = np.stack([r[0] * np.cos(phi[0]), r[0] * np.sin(phi[0]), z[0]], 1)
    side = np.stack([rho * np.cos(phi[1]), rho * np.sin(phi[1]), z[1]], 1)
    cap = np.stack([r[1] * np.cos(phi[2]), r[1] * np.sin(phi[2]), end[0]], 1)
    rim = np.stack([rho * np.cos(phi[3]), rho * np.sin(phi[3]), end[1]], 1)
    return np.concatenate([vol, side, cap, rim])


def _to_link(shape, p):
    o = shape.origin
    return p @ o[:3, :3].T + o[:3, 3]


def _assert_covered(centres, radii, pts):
    worst = np.full(len(pts), -np.inf)
    step = max(1, 4_000_000 // len(radii))
    for a in range(0, len(pts), step):
        d = np.linalg.norm(pts[a:a + step, None, :] - centres[None], axis=2)
        worst[a:a + step] = (radii[None] - d).max(axis=1)
    assert worst.min() >= -TOL, f"{int((worst < -TOL).sum())} points outside every sphere"


def _sphere_surface_points(shape, centres, radii, rng, per=40):
    """Shape-frame points on every sphere's surface (for the excess)."""
    u = rng.normal(size=(len(radii), per, 3))
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    p = (centres[:, None] + radii[:, None, None] * u).reshape(-1, 3)
    o = shape.origin
    return (p - o[:3, 3]) @ o[:3, :3]


def _box_dist(p, size):
    q = np.abs(p) - np.asarray(size) / 2
    return np.linalg.norm(np.maximum(q, 0), axis=1)


def _cyl_dist(p, rho, length):
    return np.hypot(np.maximum(np.hypot(p[:, 0], p[:, 1]) - rho, 0), np.maximum(np.abs(p[:, 2]) - length / 2, 0))


@pytest.mark.parametrize("seed", range(12))
def test_box_cover_contains_every_point_and_stays_within_max_excess(seed):
    rng = np.random.default_rng(seed)
    size = tuple(rng.uniform(0.002, 0.3, 3) * (rng.random(3) < 0.9))  # some edges zero: flat boxes
    m = float(rng.choice([0.008, 0.01, 0.02, 0.05]))
    shape = Shape("box", "l", _pose(rng), size)
    c, r = cover_shape(shape, m)
    assert c.dtype == np.float64 and r.dtype == np.float64 and c.shape == (len(r), 3)
    _assert_covered(c, r, _to_link(shape, _box_points(size, rng)))
    far = _box_dist(_sphere_surface_points(shape, c, r, rng), size).max()
    assert far <= cover_excess(shape, c, r) + 1e-12 and cover_excess(shape, c, r) <= m + 1e-12


@pytest.mark.parametrize("seed", range(12))
def test_cylinder_cover_contains_every_point_and_stays_within_max_excess(seed):
    rng = np.random.default_rng(100 + seed)
    rho, length = float(rng.uniform(0.003, 0.12)), float(rng.uniform(0.002, 0.4))
    m = float(rng.choice([0.008, 0.01, 0.02, 0.05]))
    shape = Shape("cylinder", "l", _pose(rng), (rho, length))
    c, r = cover_shape(shape, m)
    _assert_covered(c, r, _to_link(shape, _cylinder_points(rho, length, rng)))
    far = _cyl_dist(_sphere_surface_points(shape, c, r, rng), rho, length).max()
    assert far <= cover_excess(shape, c, r) + 1e-12 and cover_excess(shape, c, r) <= m + 1e-12


def test_sphere_cover_is_the_sphere_and_thin_fingers_need_few_spheres():
    o = np.eye(4)
    o[:3, 3] = [0.1, 0.2, 0.3]
    c, r = cover_shape(Shape("sphere", "l", o, (0.04,)), 0.01)
    assert np.array_equal(c, [[0.1, 0.2, 0.3]]) and np.array_equal(r, [0.04])
    finger = Shape("box", "finger", np.eye(4), (0.02, 0.01, 0.05))
    c, r = cover_shape(finger, 0.01)
    assert len(r) <= 4                       # one layer across the 1 cm thickness
    _assert_covered(c, r, _box_points(finger.size, np.random.default_rng(0)))


def test_cover_link_concatenates_and_pads():
    shapes = [Shape("sphere", "l", np.eye(4), (0.03,)), Shape("box", "l", np.eye(4), (0.1, 0.02, 0.02))]
    c0, r0 = cover_link(shapes, 0.01)
    c1, r1 = cover_link(shapes, 0.01, padding=0.005)
    assert np.array_equal(c0, c1) and np.allclose(r1 - r0, 0.005, atol=1e-15, rtol=0)
    assert len(r0) == 1 + len(cover_shape(shapes[1], 0.01)[1])
    with pytest.raises(ValueError, match="max_excess"):
        cover_shape(shapes[0], 0.0)


def _mesh_points(tri, rng, n=4000):
    """Points of the surface: vertices, points on edges and inside faces."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    k = rng.integers(0, len(tri), n)
    t = rng.random((n, 1))
    edges = np.concatenate([a[k] + t * (b[k] - a[k]), b[k] + t * (c[k] - b[k]), c[k] + t * (a[k] - c[k])])
    u, v = rng.random((2, n, 1))
    flip = (u + v) > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    faces = a[k] + u * (b[k] - a[k]) + v * (c[k] - a[k])
    return np.concatenate([tri.reshape(-1, 3), edges, faces])


def test_a_mesh_that_bounds_no_solid_is_covered_as_its_surface():
    tri = np.array([[[0, 0, 0], [0.1, 0, 0], [0, 0.08, 0.02]]], dtype=float)
    shape = Shape("mesh", "l", _pose(np.random.default_rng(3)), (), tri[0], np.array([[0, 1, 2]]))
    c, r = cover_shape(shape, 0.01)
    _assert_covered(c, r, _to_link(shape, _mesh_points(tri, np.random.default_rng(4))))
    assert cover_excess(shape, c, r) <= 0.01 + 1e-9


def _winding(tri, p):
    """Generalised winding number of the closed triangle soup at points p: the solid angles / 4 pi."""
    out = np.zeros(len(p))
    for i, q in enumerate(p):
        a, b, c = (tri[:, k] - q for k in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        div = la * lb * lc + (a * b).sum(1) * lc + (a * c).sum(1) * lb + (b * c).sum(1) * la
        out[i] = np.abs(np.arctan2(det, div).sum() / (2 * np.pi))
    return out


def _ur5_meshes(shared_data):
    trimesh = need("trimesh")
    d = shared_data / "robots/example-robot-data/robots/ur_description/meshes/ur5/collision"
    files = sorted(d.glob("*.stl"))
    if not files:
        pytest.skip(f"no UR5 collision meshes in {d}")
    return trimesh, files


@pytest.mark.parametrize("m", [0.02, 0.01])
def test_ur5_collision_meshes_are_covered(shared_data, m):
    trimesh, files = _ur5_meshes(shared_data)
    rng = np.random.default_rng(7)
    counts = {}
    # at 1 cm the three smallest links (the others take seconds to sample; the counts are in the report)
    for f in files if m == 0.02 else [f for f in files if f.stem in ("base", "wrist1", "wrist3")]:
        mesh = trimesh.load(f, force="mesh", process=False)     # the triangles as in the file
        tri = np.asarray(mesh.triangles, dtype=float)
        shape = Shape("mesh", "l", _pose(rng), (), np.asarray(mesh.vertices), np.asarray(mesh.faces))
        c, r = cover_shape(shape, m)
        counts[f.stem] = len(r)
        solid = trimesh.load(f, force="mesh")                  # merged: watertight, for the oracle
        assert solid.is_watertight
        inside = trimesh.sample.volume_mesh(solid, 1000)
        _assert_covered(c, r, _to_link(shape, np.concatenate([_mesh_points(tri, rng), inside])))
        if m == 0.02:  # the excess, by trimesh's own signed distance (positive inside) on sphere surfaces
            pick = rng.choice(len(r), min(len(r), 60), replace=False)
            p = _sphere_surface_points(shape, c[pick], r[pick], rng, per=10)
            # (trimesh's signed_distance and contains() get the side wrong at some points: its ray tests)
            _, gap, _ = trimesh.proximity.closest_point(solid, p)
            far = float(np.max(np.where(_winding(tri, p) > 0.5, 0.0, gap)))
            assert far <= m * (1 + 1e-6) + 1e-9, (f.stem, far)
    print(f"UR5 cover sphere counts at max_excess {m}: {counts}")
