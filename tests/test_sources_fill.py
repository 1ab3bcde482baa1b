"""The interior fill of closed meshes whose vertices reach far from the grid: filled exactly, never dropped.

The oracle is independent of core/mesh.py: a voxel centre is inside a tetrahedron iff it is on the inner
side of all four face planes, decided with 3x3 determinants in ``fractions.Fraction``.
"""

from __future__ import annotations

import subprocess
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from conftest import EXE
from test_sources_mesh_exact import clip_meets_box
from voxcegar.core.mesh import interior_voxels

FACES = [(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)]  # outward for the vertex order used below


def _det(a, b, c):
    return (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0]))


def exact_inside(tet: np.ndarray, p) -> bool:
    """Is the point p strictly inside the tetrahedron (4, 3) float? Exact."""
    v = [[Fraction(float(x)) for x in q] for q in tet]
    p = [Fraction(x) for x in p]
    for i in range(4):
        a, b, c = (v[j] for j in range(4) if j != i)
        d = v[i]
        sub = lambda u, w: [u[k] - w[k] for k in range(3)]  # noqa: E731
        side_d = _det(sub(b, a), sub(c, a), sub(d, a))
        side_p = _det(sub(b, a), sub(c, a), sub(p, a))
        if side_p * side_d <= 0:
            return False
    return True


def tet_triangles(tet: np.ndarray) -> np.ndarray:
    """(4, 3) vertices -> (4, 3, 3) triangles, consistently oriented (a closed surface)."""
    # orient so that the first face's normal points away from the fourth vertex
    a, b, c, d = tet
    if np.dot(np.cross(c - a, b - a), d - a) > 0:
        tet = tet[[0, 2, 1, 3]]
    return tet[np.array(FACES)]


@pytest.mark.parametrize("far", [1e3, 1e12, 1e16, 1e40])
def test_fill_with_a_far_vertex_matches_the_exact_inside_test(far):
    """A tetrahedron with three vertices near the grid and one ``far`` voxels away: every voxel off the
    surface is filled iff its centre is inside (up to 1e40 voxels: int64, Python integers, fractions)."""
    n = 16
    tet = np.array([[-5.25, -4.5, 3.3], [31.0, -5.5, 5.1], [-4.75, 30.5, 9.7],
                    [0.37 * far, 0.21 * far, 1.0 * far]])
    tri = tet_triangles(tet)
    occ = interior_voxels(tri, n)
    ft = [[[Fraction(float(x)) for x in p] for p in t] for t in tri]
    wrong, checked = [], 0
    for i, j, k in np.ndindex(n, n, n):
        lo, hi = (Fraction(i), Fraction(j), Fraction(k)), (Fraction(i + 1), Fraction(j + 1), Fraction(k + 1))
        if any(clip_meets_box(t, lo, hi) for t in ft):
            continue  # a surface voxel (exactly): SOLID anyway, the fill may say either
        checked += 1
        want = exact_inside(tet, (Fraction(2 * i + 1, 2), Fraction(2 * j + 1, 2), Fraction(2 * k + 1, 2)))
        if bool(occ[i, j, k]) != want:
            wrong.append((i, j, k, want))
    assert not wrong, f"{len(wrong)} voxels classified wrongly, e.g. {wrong[:5]}"
    assert checked > n ** 3 // 2
    inside = int(occ.sum())
    assert 0 < inside < n ** 3  # the grid is cut by the tetrahedron: the test decides something


def test_fill_of_a_huge_slanted_box_around_the_grid():
    """A closed box 1e13 voxels wide, rotated, enclosing the whole grid: every voxel is inside."""
    n = 8
    from conftest import need
    trimesh = need("trimesh")
    box = trimesh.creation.box(extents=[2e13, 2e13, 2e13])
    rot = trimesh.transformations.rotation_matrix(0.3, [1, 2, 3])
    box.apply_transform(rot)
    box.apply_translation([4, 4, 4])
    occ = interior_voxels(np.asarray(box.triangles), n)
    assert occ.all()


def _far_tetra_obj(path: Path, far_m: float) -> np.ndarray:
    """A tetrahedron (metres) cutting a 1 m cube at the origin, one vertex ``far_m`` away; written as OBJ."""
    tet = np.array([[-5.25, -4.5, 3.3], [31.0, -5.5, 5.1], [-4.75, 30.5, 9.7], [0.37, 0.21, 1.0]]) / 16
    tet[3] *= far_m * 16
    tri = tet_triangles(tet)
    verts = tri.reshape(-1, 3)
    lines = [f"v {x!r} {y!r} {z!r}\n" for x, y, z in verts.tolist()]
    lines += [f"f {3 * f + 1} {3 * f + 2} {3 * f + 3}\n" for f in range(4)]
    path.write_text("".join(lines))
    return tet


def test_a_motion_inside_a_far_reaching_closed_mesh_collides(tmp_path):
    """Inside the closed solid, far from its surface: UNSAFE (it used to be SAFE with only a note)."""
    from conftest import need
    need("trimesh")
    tet = _far_tetra_obj(tmp_path / "far.obj", 1e11)
    a, b = [0.45, 0.45, 0.8], [0.55, 0.5, 0.85]
    for p in (a, b):  # the motion is inside the tetrahedron, by the exact test
        assert exact_inside(tet, p)
    scen = tmp_path / "s.toml"
    scen.write_text(
        'name = "inside a far-reaching solid"\n'
        '[environment]\nmesh = "far.obj"\nresolution = 16\nbounds = {min = [0, 0, 0], size = 1.0}\n'
        '[robot]\nradius = 0.01\n[motion]\nstep = 0.01\n'
        f'[[motion.segment]]\nname = "inside"\nwaypoints = [{a}, {b}]\n'
        '[verify]\nbase = 2\nbackend = "explicit"\n')
    r = subprocess.run([str(EXE), "verify", str(scen), "--quiet"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, (r.returncode, r.stdout[-2000:], r.stderr)
    assert "UNSAFE" in r.stdout and "not filled" not in r.stdout + r.stderr
    assert "Warning" not in r.stderr  # trimesh's merge of huge coordinates warns; it must not reach the user
