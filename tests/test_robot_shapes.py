"""Exact shape-vs-voxel contact: the witness pair against python-fcl's distance and against a dual
certificate (a separating direction's support gap), witness points checked by independent membership
tests, and exact tangents, near misses and thin fingers."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from conftest import need
from voxcegar.core.robot.shapes import separation_along, shape_box_witness, shape_contact

fcl = need("fcl")


@dataclass(frozen=True, eq=False)
class Shape:
    """The fields of voxcegar.core.robot.urdf.Shape."""

    kind: str
    link: str
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))
    size: tuple[float, ...] = ()
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


def _rot(rng) -> np.ndarray:
    w, x, y, z = (q := rng.normal(size=4)) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _random_case(kind, rng, n=60):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = _rot(rng), rng.uniform(-0.1, 0.1, 3)
    o = np.eye(4)
    o[:3, :3], o[:3, 3] = _rot(rng), rng.uniform(-0.05, 0.05, 3)
    if kind == "box":
        size = tuple(rng.uniform(0.005, 0.2, 3))
    elif kind == "cylinder":
        size = (float(rng.uniform(0.01, 0.1)), float(rng.uniform(0.01, 0.3)))
    else:
        size = (float(rng.uniform(0.01, 0.1)),)
    lo = rng.uniform(-0.3, 0.3, (n, 3))
    return Shape(kind, "l", o, size), T, lo, lo + rng.uniform(0, 0.06, (n, 3))


def _local(F, p):
    return (p - F[:3, 3]) @ F[:3, :3]


def _inside(kind, size, q, tol=1e-12):
    """Independent membership of shape-frame points q (k, 3)."""
    if kind == "box":
        return np.all(np.abs(q) <= np.asarray(size) / 2 + tol, axis=1)
    if kind == "cylinder":
        return (np.hypot(q[:, 0], q[:, 1]) <= size[0] + tol) & (np.abs(q[:, 2]) <= size[1] / 2 + tol)
    return np.linalg.norm(q, axis=1) <= size[0] + tol


def _support(kind, size, F, n):
    """max over the shape of n . x, n (k, 3) world directions (closed form per kind)."""
    m = n @ F[:3, :3]
    if kind == "box":
        s = np.abs(m) @ (np.asarray(size) / 2)
    elif kind == "cylinder":
        s = size[0] * np.hypot(m[:, 0], m[:, 1]) + size[1] / 2 * np.abs(m[:, 2])
    else:
        s = size[0] * np.linalg.norm(m, axis=1)
    return n @ F[:3, 3] + s


def _fcl_geom(kind, size):
    return {"box": lambda: fcl.Box(*size), "cylinder": lambda: fcl.Cylinder(*size),
            "sphere": lambda: fcl.Sphere(*size)}[kind]()


def _fcl_distance(geom, F, lo, hi):
    o1 = fcl.CollisionObject(geom, fcl.Transform(F[:3, :3], F[:3, 3]))
    out = []
    for a, b in zip(lo, hi, strict=True):
        o2 = fcl.CollisionObject(fcl.Box(*(b - a)), fcl.Transform(np.eye(3), (a + b) / 2))
        hit = fcl.collide(o1, o2, fcl.CollisionRequest(), fcl.CollisionResult())
        d = fcl.distance(o1, o2, fcl.DistanceRequest(enable_nearest_points=True), fcl.DistanceResult())
        out.append(0.0 if hit else max(d, 0.0))
    return np.array(out)


@pytest.mark.parametrize("kind", ["box", "cylinder", "sphere"])
def test_convex_witness_against_fcl_and_a_dual_certificate(kind):
    rng = np.random.default_rng({"box": 1, "cylinder": 2, "sphere": 3}[kind])
    diffs = []
    for _ in range(25):
        shape, T, lo, hi = _random_case(kind, rng)
        F = T @ shape.origin
        d, ps, pb = shape_box_witness(shape, T, lo, hi)
        assert np.all((pb >= lo) & (pb <= hi))                                    # in the closed box, exactly
        assert np.all(_inside(kind, shape.size, _local(F, ps)))                  # in the shape, to 1e-12
        assert np.allclose(d, np.linalg.norm(ps - pb, axis=1), rtol=0, atol=1e-15)
        ref = _fcl_distance(_fcl_geom(kind, shape.size), F, lo, hi)
        assert np.all(d[ref == 0] <= 1e-9)                                       # FCL: they intersect
        assert np.all(d <= ref + 1e-9)   # never worse than FCL's own pair (FCL's GJK is the looser one)
        # a lower bound from the witness direction: min over the box of n.y - max over the shape of n.x
        sep = d > 1e-9
        n = (pb - ps)[sep] / d[sep, None]
        lower = np.sum(np.where(n > 0, lo[sep], hi[sep]) * n, axis=1) - _support(kind, shape.size, F, n)
        assert np.all(d[sep] - lower <= 1e-9)                                    # exact to 1e-9 m
        diffs.append(np.abs(d - ref)[ref > 0])
    diffs = np.concatenate(diffs)
    print(f"{kind}: |ours - FCL| over {len(diffs)} separated pairs: median {np.median(diffs):.2e}, "
          f"max {diffs.max():.2e}; within 1e-6: {np.mean(diffs <= 1e-6):.1%}")
    if kind == "sphere":
        assert diffs.max() <= 1e-9


@pytest.mark.parametrize("kind", ["box", "cylinder", "sphere"])
def test_separation_along_any_direction_is_a_lower_bound(kind):
    """separation_along is the gap between the closed-form supports (written here on their own) along any unit
    direction, so it never exceeds the distance (here bounded above by the witness pair, whose points are
    checked in the shape and the box), and along the witness direction it is the distance to 1e-9 m."""
    rng = np.random.default_rng({"box": 11, "cylinder": 12, "sphere": 13}[kind])
    for _ in range(25):
        shape, T, lo, hi = _random_case(kind, rng)
        F = T @ shape.origin
        d, ps, pb = shape_box_witness(shape, T, lo, hi)
        assert np.all(_inside(kind, shape.size, _local(F, ps))) and np.all((pb >= lo) & (pb <= hi))
        n = rng.normal(size=(len(lo), 3))
        n /= np.linalg.norm(n, axis=1)[:, None]
        got = separation_along(shape, T, lo, hi, n)
        want = np.sum(np.where(n > 0, lo, hi) * n, axis=1) - _support(kind, shape.size, F, n)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        assert np.all(got <= d + 1e-12)
        sep = d > 1e-9
        along = separation_along(shape, T, lo[sep], hi[sep], (pb - ps)[sep] / d[sep, None])
        assert np.all(along <= d[sep] + 1e-12) and np.all(d[sep] - along <= 1e-9)


def _frame(R=None, t=(0, 0, 0)):
    F = np.eye(4)
    if R is not None:
        F[:3, :3] = R
    F[:3, 3] = t
    return F


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_exact_tangents_near_misses_rims_and_fingers():
    box = Shape("box", "l", np.eye(4), (0.2, 0.2, 0.2))
    # a voxel face on the box face: distance 0, contact at reach 0
    lo, hi = np.array([[0.1, -0.05, -0.05]]), np.array([[0.2, 0.05, 0.05]])
    d, _, _ = shape_box_witness(box, np.eye(4), lo, hi)
    assert d[0] == 0.0 and shape_contact(box, np.eye(4), lo, hi, 0.0) == 0
    # the box turned 45 degrees about z: its vertical edge at x = 0.1 sqrt(2) faces a voxel 1 um away
    T = _frame(_rz(np.pi / 4))
    x = 0.1 * np.sqrt(2) + 1e-6
    lo, hi = np.array([[x, -0.01, -0.01]]), np.array([[x + 0.01, 0.01, 0.01]])
    d, _, _ = shape_box_witness(box, T, lo, hi)
    assert abs(d[0] - 1e-6) <= 1e-12
    assert shape_contact(box, T, lo, hi, 0.0) == -1 and shape_contact(box, T, lo, hi, 1.5e-6) == 0
    # edge against edge, crossed: the box edge along z at (0.1, 0.1) vs a voxel edge along x above it
    lo, hi = np.array([[0.0, 0.1 + 3e-7, 0.1 + 4e-7]]), np.array([[0.3, 0.2, 0.2]])
    d, _, _ = shape_box_witness(box, np.eye(4), lo, hi)
    assert abs(d[0] - 5e-7) <= 1e-12
    # a cylinder's rim near a voxel corner: the corner at 45 degrees, off the rim by (3, 4) um
    cyl = Shape("cylinder", "l", np.eye(4), (0.05, 0.2))
    u = np.array([1, 1, 0]) / np.sqrt(2)
    corner = (0.05 + 3e-6) * u + np.array([0, 0, 0.1 + 4e-6])
    d, ps, pb = shape_box_witness(cyl, np.eye(4), corner[None], corner[None] + 0.01)
    assert abs(d[0] - 5e-6) <= 1e-11 and np.allclose(pb[0], corner, atol=1e-15)
    assert shape_contact(cyl, np.eye(4), corner[None], corner[None] + 0.01, 5e-6) == 0
    assert shape_contact(cyl, np.eye(4), corner[None], corner[None] + 0.01, 4.9e-6) == -1
    # a thin finger (1 cm) tilted, a voxel grazing its broad face; the first of several boxes is named
    finger = Shape("box", "finger", _frame(_rz(0.3), (0.02, 0, 0)), (0.01, 0.04, 0.08))
    T = _frame(None, (0.1, 0.2, 0.3))
    F = T @ finger.origin
    face = F[:3, 3] + F[:3, 0] * 0.005          # centre of the +x face, world
    normal = F[:3, 0]
    far = face + normal * 0.5
    p = face + normal * 2e-4                     # a voxel corner 0.2 mm off the face, cube beyond it
    lo = np.array([far, p + np.where(normal > 0, 0, -0.01), p + np.where(normal > 0, 0, -0.01)])
    lo[0] -= 0.005
    hi = lo + 0.01
    d, _, _ = shape_box_witness(finger, T, lo, hi)
    assert d[0] > 0.4 and abs(d[1] - 2e-4) <= 1e-9
    assert shape_contact(finger, T, lo, hi, 2e-4 + 1e-9) == 1
    assert shape_contact(finger, T, lo, hi, 1e-4) == -1


def _on_triangles(tri, p, tol=1e-12):
    """Independent membership: p (k, 3) lies on some triangle (plane distance and barycentrics)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n, axis=1)
    ok = np.zeros(len(p), dtype=bool)
    for i, q in enumerate(p):
        good = nn > 0
        off = np.abs(np.einsum("ij,ij->i", q - a, n)) / np.where(good, nn, 1)
        # barycentrics from sub-areas (signed along n)
        w = [np.einsum("ij,ij->i", np.cross(v1 - q, v2 - q), n) / np.where(good, nn * nn, 1)
             for v1, v2 in ((b, c), (c, a), (a, b))]
        ok[i] = bool(np.any(good & (off <= tol) & (w[0] >= -tol) & (w[1] >= -tol) & (w[2] >= -tol)))
    return ok


def _mesh_case(trimesh, shared_data=None):
    if shared_data is not None:
        d = shared_data / "robots/example-robot-data/robots/ur_description/meshes/ur5/collision/wrist3.stl"
        if not d.is_file():
            pytest.skip(f"{d} is absent")
        m = trimesh.load(d, force="mesh", process=False)
    else:
        m = trimesh.creation.icosphere(subdivisions=1, radius=0.05)
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)


@pytest.mark.parametrize("source", ["icosphere", "ur5_wrist3"])
def test_mesh_witness_against_fcl(source, request):
    trimesh = need("trimesh")
    shared = request.getfixturevalue("shared_data") if source == "ur5_wrist3" else None
    v, f = _mesh_case(trimesh, shared)
    rng = np.random.default_rng(5)
    shape = Shape("mesh", "l", _frame(_rot(rng), (0.01, 0, 0.02)), (), v, f)
    T = _frame(_rot(rng), (0.0, 0.01, 0.0))
    F = T @ shape.origin
    centre = (v.min(0) + v.max(0)) / 2 @ F[:3, :3].T + F[:3, 3]
    lo = centre + rng.uniform(-0.12, 0.12, (40, 3))
    hi = lo + rng.uniform(0.002, 0.03, (40, 3))
    d, ps, pb = shape_box_witness(shape, T, lo, hi)
    assert np.all((pb >= lo) & (pb <= hi))
    assert np.all(_on_triangles(v[f], _local(F, ps)))
    bvh = fcl.BVHModel()
    bvh.beginModel(len(v), len(f))
    bvh.addSubModel(v, f)
    bvh.endModel()
    ref = _fcl_distance(bvh, F, lo, hi)
    sep = ref > 0
    print(f"{source}: max |ours - FCL| over {int(sep.sum())} separated boxes: {np.abs(d - ref)[sep].max():.2e}")
    assert np.all(np.abs(d - ref)[sep] <= 1e-6)
    assert np.all(d <= ref + 1e-9)


def test_no_boxes_and_bad_input():
    s = Shape("sphere", "l", np.eye(4), (0.1,))
    d, ps, pb = shape_box_witness(s, np.eye(4), np.zeros((0, 3)), np.zeros((0, 3)))
    assert d.shape == (0,) and ps.shape == (0, 3) and shape_contact(s, np.eye(4), np.zeros((0, 3)),
                                                                    np.zeros((0, 3)), 0.0) == -1
    with pytest.raises(ValueError, match="lo <= hi"):
        shape_box_witness(s, np.eye(4), np.ones((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="kind"):
        shape_box_witness(Shape("capsule", "l", np.eye(4), (0.1, 0.2)), np.eye(4), np.zeros((1, 3)),
                          np.ones((1, 3)))
