"""The triangle/voxel test against an independent exact one, and the sliver that used to be missed end to end.

The oracle clips the triangle by the six closed half-spaces of the voxel (Sutherland-Hodgman) in
``fractions.Fraction`` arithmetic: the triangle meets the closed voxel iff something is left. Every float
is converted exactly, so the oracle has no rounding at all.
"""

from __future__ import annotations

import subprocess
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from conftest import EXE

from voxcegar.core.mesh import surface_voxels



def clip_meets_box(tri, box_lo, box_hi) -> bool:
    """True iff the (possibly degenerate) triangle meets the closed box; exact.

    tri : 3 points of 3 Fractions; box_lo, box_hi : 3 Fractions each. The closed polyline v0 v1 v2 is
    clipped plane by plane; its hull is the triangle (or segment, or point) cut by the half-spaces so far,
    so the result is empty iff the intersection is.
    """
    poly = [tuple(p) for p in tri]
    for axis in range(3):
        for bound, keep_below in ((box_hi[axis], True), (box_lo[axis], False)):
            def inside(p, axis=axis, bound=bound, keep_below=keep_below):  # this pass's plane
                return p[axis] <= bound if keep_below else p[axis] >= bound
            out = []
            for i, cur in enumerate(poly):
                prev = poly[i - 1]
                if inside(cur):
                    if not inside(prev):
                        out.append(_cut(prev, cur, axis, bound))
                    out.append(cur)
                elif inside(prev):
                    out.append(_cut(prev, cur, axis, bound))
            poly = out
            if not poly:
                return False
    return True


def _cut(p, q, axis, bound):
    t = (bound - p[axis]) / (q[axis] - p[axis])
    return tuple(p[j] + t * (q[j] - p[j]) if j != axis else bound for j in range(3))


def exact_voxels(tri: np.ndarray, n: int, grow: Fraction = Fraction(0)) -> set:
    """Voxels of an n^3 grid that the triangle (3, 3) float meets, the voxel grown by ``grow`` on each side."""
    ft = [[Fraction(float(x)) for x in p] for p in tri]
    lo = [min(p[a] for p in ft) for a in range(3)]
    hi = [max(p[a] for p in ft) for a in range(3)]
    rng = []
    for a in range(3):  # voxel i can meet only if i - grow <= hi and i + 1 + grow >= lo
        i0 = max(0, int(np.floor(float(lo[a] - 1 - grow))) - 1)
        i1 = min(n - 1, int(np.floor(float(hi[a] + grow))) + 1)
        rng.append(range(i0, i1 + 1))
    out = set()
    for i in rng[0]:
        for j in rng[1]:
            for k in rng[2]:
                blo = (Fraction(i) - grow, Fraction(j) - grow, Fraction(k) - grow)
                bhi = (Fraction(i + 1) + grow, Fraction(j + 1) + grow, Fraction(k + 1) + grow)
                if clip_meets_box(ft, blo, bhi):
                    out.add((i, j, k))
    return out


def test_the_oracle_on_hand_cases():
    """The exact clipper itself, on cases whose answer is plain geometry."""
    F = Fraction
    box = ((F(0),) * 3, (F(1),) * 3)
    pt = lambda *c: tuple(F(x) for x in c)  # noqa: E731
    assert clip_meets_box([pt(1, 1, 1)] * 3, *box)                                    # a corner, touching
    assert not clip_meets_box([pt(1, 1, F(1) + F(1, 10**30))] * 3, *box)              # just off the corner
    assert clip_meets_box([pt(-1, 2, 0), pt(2, -1, 0), pt(2, -1, 0)], *box)           # a segment across the face z = 0
    assert clip_meets_box([pt(-1, 3, 0), pt(3, -1, 0), pt(3, -1, 0)], *box)           # x + y = 2: only the corner (1, 1, 0)
    assert not clip_meets_box([pt(-1, F(7, 2), 0), pt(F(7, 2), -1, 0), pt(F(7, 2), -1, 0)], *box)  # x + y = 2.5 misses
    assert clip_meets_box([pt(1, 0, 2), pt(1, 0, -2), pt(1, 5, 9)], *box)             # touches the edge x=1, y=0
    assert not clip_meets_box([pt(2, 2, 2), pt(3, 2, 2), pt(2, 3, 2)], *box)
    assert clip_meets_box([pt(-5, -5, F(1, 2)), pt(9, -5, F(1, 2)), pt(-5, 9, F(1, 2))], *box)  # a big plane through it
    # a triangle around the box, not touching: its plane x + y + z = 3.5 misses the unit cube (max 3)
    assert not clip_meets_box([pt(F(7, 2), 0, 0), pt(0, F(7, 2), 0), pt(0, 0, F(7, 2))], *box)
    assert clip_meets_box([pt(3, 0, 0), pt(0, 3, 0), pt(0, 0, 3)], *box)              # x + y + z = 3: the corner


def _adversarial(rng, n: int, count: int) -> list[np.ndarray]:
    """Triangles in voxel units on an n^3 grid: random, slivers, degenerate, axis-aligned, exact contacts."""
    out = []
    def r3(lo=-0.5, hi=None):
        return rng.uniform(lo, n + 0.5 if hi is None else hi, 3)
    for c in range(count):
        kind = c % 9
        a = r3()
        if kind == 0:  # random, small to medium
            t = a + rng.uniform(-2.5, 2.5, (3, 3))
            t[0] = a
        elif kind == 1:  # a sliver: the third vertex on the segment up to rounding
            d = rng.uniform(-3, 3, 3)
            s = rng.uniform(0.01, 0.99)
            t = np.array([a, a + d, a + s * d])
        elif kind == 2:  # a sliver nudged off the line by ~1e-15 relative
            d = rng.uniform(-3, 3, 3)
            s = rng.uniform(0.01, 0.99)
            t = np.array([a, a + d, a + s * d + rng.normal(0, 1e-15, 3)])
        elif kind == 3:  # degenerate: a segment (two equal vertices) or a point
            b = a + rng.uniform(-3, 3, 3)
            t = np.array([a, b, b]) if rng.random() < 0.7 else np.array([a, a, a])
        elif kind == 4:  # axis-aligned: in a voxel face plane, on lattice or half-lattice points
            t = np.round(rng.uniform(0, n, (3, 3)) * 2) / 2
            t[:, rng.integers(3)] = float(rng.integers(0, n + 1))
        elif kind == 5:  # integer vertices: edges and vertices exactly on voxel faces, edges, corners
            t = rng.integers(0, n + 1, (3, 3)).astype(float)
            t = t[0] + np.clip(t - t[0], -2, 2)
        elif kind == 6:  # a vertex exactly on a voxel corner, the rest pointing away (touches only there)
            corner = rng.integers(1, n, 3).astype(float)
            sgn = rng.choice([-1.0, 1.0], 3)
            t = np.array([corner, corner + sgn * rng.uniform(0, 2, 3), corner + sgn * rng.uniform(0, 2, 3)])
        elif kind == 7:  # an edge lying on a voxel edge line (two coordinates integer)
            p = rng.integers(1, n, 3).astype(float)
            ax = rng.integers(3)
            q = p.copy()
            q[ax] += rng.uniform(-2, 2)
            t = np.array([p, q, p + rng.uniform(-2, 2, 3)])
        else:  # a long thin sliver across many voxels, nearly parallel to an axis
            d = np.zeros(3)
            d[rng.integers(3)] = rng.uniform(2, n)
            d += rng.normal(0, 1e-9, 3)
            t = np.array([a, a + d, a + d * rng.uniform(0.2, 0.8) + rng.normal(0, 1e-14, 3)])
        out.append(np.asarray(t, dtype=float))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_surface_voxels_never_miss_what_exact_clipping_finds(seed):
    """Zero misses against the exact oracle, over random and adversarial triangles; extras only within 1e-5."""
    n = 8
    rng = np.random.default_rng(seed)
    tris = _adversarial(rng, n, 1200)
    misses, extras, far_extras = [], 0, []
    for t in tris:
        occ = surface_voxels(t[None], n)
        got = {tuple(map(int, v)) for v in np.argwhere(occ)}
        want = exact_voxels(t, n)
        if want - got:
            misses.append((t.tolist(), sorted(want - got)))
        more = got - want
        if more:
            extras += len(more)
            near = exact_voxels(t, n, grow=Fraction(1, 10**5))
            if more - near:
                far_extras.append((t.tolist(), sorted(more - near)))
    assert not misses, f"{len(misses)} triangles lose voxels, e.g. {misses[:2]}"
    assert not far_extras, f"voxels marked though 1e-5 voxel or more away: {far_extras[:2]}"


def test_sliver_batch_in_one_call_matches_triangle_by_triangle():
    """The vectorised batch gives the union of the single-triangle results (no cross-talk between rows)."""
    rng = np.random.default_rng(7)
    tris = np.stack(_adversarial(rng, 8, 400))
    together = surface_voxels(tris, 8)
    one = np.zeros_like(together)
    for t in tris:
        surface_voxels(t[None], 8, occ=one)
    assert np.array_equal(together, one)


def test_far_coordinates_stay_conservative():
    """A huge triangle (vertices 1e12 voxels away) crossing the grid: its voxels by the exact oracle are kept."""
    n = 8
    t = np.array([[-1e12, -1e12, 3.3], [1e12 + 0.7, -1e12, 3.3 + 1e-3], [0.25, 1e12, 3.3 - 2e-3]])
    occ = surface_voxels(t[None], n)
    # the plane passes z ~ 3.3 everywhere in the grid: the z = 3 layer is hit, by the exact test too
    want = set()
    for i in range(n):
        for j in range(n):
            for k in (2, 3, 4):
                ft = [[Fraction(float(x)) for x in p] for p in t]
                if clip_meets_box(ft, (Fraction(i), Fraction(j), Fraction(k)),
                                  (Fraction(i + 1), Fraction(j + 1), Fraction(k + 1))):
                    want.add((i, j, k))
    got = {tuple(map(int, v)) for v in np.argwhere(occ)}
    assert want and want <= got


# --- end to end: a sliver that a motion crosses ------------------------------------------------------

SLIVER = np.array([[0.36192821256609686, 0.2758420346771626, 0.21213434342620127],   # metres; the third
                   [0.5744134757963288, 0.11543648698231665, 0.505425314513534],     # vertex lies on the
                   [0.45062018752240973, 0.20888828643726687, 0.33455485893463577]])  # first edge, to rounding


def _sliver_obj(path: Path) -> np.ndarray:
    """Write an OBJ with the one sliver triangle (a needle about 0.4 m long); return its vertices."""
    path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in SLIVER.tolist()) + "f 1 2 3\n")
    return SLIVER


def test_sliver_triangle_has_a_noisy_normal(tmp_path):
    """The scene below is the case in point: trimesh reads the vertices bit-exactly, the normal is noise."""
    from conftest import need
    trimesh = need("trimesh")
    v = _sliver_obj(tmp_path / "s.obj")
    m = trimesh.load(str(tmp_path / "s.obj"), force="mesh", process=False)
    assert np.array_equal(np.asarray(m.triangles)[0], v)
    u = v * 16  # voxel units of the scene's grid (origin 0, voxel 1/16 m)
    nrm = np.cross(u[1] - u[0], u[2] - u[1])
    assert np.abs(nrm).max() < 1e-12 * np.abs(u[1] - u[0]).max() ** 2


def test_a_motion_through_a_sliver_collides(tmp_path):
    """A small sphere moving straight through the needle's midpoint must be UNSAFE (it was SAFE)."""
    from conftest import need
    need("trimesh")
    v = _sliver_obj(tmp_path / "sliver.obj")
    mid = (v[0] + v[1]) / 2
    across = np.cross(v[1] - v[0], [1.0, 0.0, 0.0])
    across /= np.linalg.norm(across)
    a, b = (mid - 0.15 * across).tolist(), (mid + 0.15 * across).tolist()
    scen = tmp_path / "s.toml"
    scen.write_text(
        'name = "through a sliver"\n'
        '[environment]\nmesh = "sliver.obj"\nresolution = 16\nbounds = {min = [0, 0, 0], size = 1.0}\n'
        'fill = false\n'
        '[robot]\nradius = 0.005\n'
        '[motion]\nstep = 0.005\n'
        f'[[motion.segment]]\nname = "across"\nwaypoints = [[{a[0]!r}, {a[1]!r}, {a[2]!r}], '
        f'[{b[0]!r}, {b[1]!r}, {b[2]!r}]]\n'
        '[verify]\nbase = 2\nbackend = "explicit"\n')
    r = subprocess.run([str(EXE), "verify", str(scen), "--quiet"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, (r.returncode, r.stdout[-2000:], r.stderr)
    assert "UNSAFE" in r.stdout
