"""Box rasterisation: a voxel is SOLID iff the closed voxel cube meets the closed box, on every side.

The oracle tests each voxel separately, in ``fractions.Fraction`` of the given floats: voxel i on an axis
spans [t + i s / n, t + (i + 1) s / n], and two closed intervals meet iff max(lows) <= min(highs).
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest

from voxcegar.core.grid import rasterize_boxes


def oracle(boxes, translate, scale, n) -> np.ndarray:
    t = [Fraction(float(v)) for v in translate]
    vs = Fraction(float(scale)) / n
    out = np.zeros((n, n, n), dtype=bool)
    for lo, hi in boxes:
        meet = []
        for a in range(3):
            lo_a, hi_a = Fraction(float(lo[a])), Fraction(float(hi[a]))
            meet.append([max(lo_a, t[a] + i * vs) <= min(hi_a, t[a] + (i + 1) * vs) for i in range(n)])
        for i, j, k in itertools.product(range(n), repeat=3):
            if meet[0][i] and meet[1][j] and meet[2][k]:
                out[i, j, k] = True
    return out


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("side", ["min", "max"])
def test_a_face_on_a_voxel_boundary_marks_the_voxel_beyond_it(axis, side):
    """A box whose min (or max) face lies exactly on the boundary between voxels 3 and 4 (x = 0.5 in a
    unit cube of 8): both voxels are SOLID, on the min side as on the max side."""
    lo, hi = [0.3, 0.3, 0.3], [0.7, 0.7, 0.7]
    if side == "min":
        lo[axis] = 0.5      # the face x = 0.5: voxel 3 ([0.375, 0.5]) touches it from below
    else:
        hi[axis] = 0.5      # voxel 4 ([0.5, 0.625]) touches it from above
    g = rasterize_boxes([(lo, hi)], (0, 0, 0), 1.0, 8)
    line = g.occupancy[tuple(slice(None) if a == axis else 4 for a in range(3))]
    want = {"min": [3, 4, 5], "max": [2, 3, 4]}[side]
    assert np.flatnonzero(line).tolist() == want
    assert np.array_equal(g.occupancy, oracle([(lo, hi)], (0, 0, 0), 1.0, 8))


def test_a_box_of_zero_thickness_on_a_boundary_marks_both_layers():
    """A flat box lying in the plane z = 0.25 (a voxel boundary) touches the layers on both sides."""
    g = rasterize_boxes([((0.1, 0.1, 0.25), (0.9, 0.9, 0.25))], (0, 0, 0), 1.0, 8)
    assert np.flatnonzero(g.occupancy.any(axis=(0, 1))).tolist() == [1, 2]


def test_the_grid_corner_touched_from_outside_is_solid():
    """A box ending exactly on the grid's min corner (all three faces) touches voxel (0, 0, 0) only."""
    g = rasterize_boxes([((-1.0, -1.0, -1.0), (0.0, 0.0, 0.0))], (0, 0, 0), 1.0, 8)
    assert np.argwhere(g.occupancy).tolist() == [[0, 0, 0]]
    g = rasterize_boxes([((1.0, 1.0, 1.0), (2.0, 2.0, 2.0))], (0, 0, 0), 1.0, 8)
    assert np.argwhere(g.occupancy).tolist() == [[7, 7, 7]]


@pytest.mark.parametrize("frame", [((0.0, 0.0, 0.0), 1.0, 8), ((0.1, -0.3, 0.7), 1.6, 16),
                                   ((-2.5, 1.25, 0.0), 0.8, 4)])
def test_random_boxes_with_faces_on_boundaries_match_the_oracle(frame):
    """Random boxes whose faces are snapped to voxel boundaries (as floats computed from the frame, so in
    non-dyadic frames a face may fall a hair either side), contacts on both sides of every axis."""
    translate, scale, n = frame
    rng = np.random.default_rng(5)
    vs = scale / n
    for _ in range(60):
        lo, hi = [], []
        for a in range(3):
            i, j = sorted(rng.integers(-1, n + 2, 2))
            f_lo, f_hi = translate[a] + i * vs, translate[a] + j * vs
            if rng.random() < 0.3:  # a face inside a voxel
                f_hi = f_lo + rng.uniform(0, 2) * vs
            lo.append(f_lo)
            hi.append(max(f_lo, f_hi))
        boxes = [(lo, hi)]
        got = rasterize_boxes(boxes, translate, scale, n).occupancy
        assert np.array_equal(got, oracle(boxes, translate, scale, n)), (lo, hi)
