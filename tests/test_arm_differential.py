"""A few scenes of bench/differential_arm.py's campaign, judged by its independent oracle (yourdfpy + fcl).

Each scene is generated from its seed exactly as the campaign makes it, run through the CLI (``voxcegar verify
--base 4 --max M --json``) and judged by the campaign's own comparison (``run_scene``): no SAFE where the oracle
has a contact, no UNSAFE whose reported link and joints fcl (refined by brute force) puts farther than the
clearance + padding + 1e-6 m from the reported voxel, no contact after the oracle's first one, and the backends
agree. The scenes were picked from the campaign of ``--seed 1`` for their speed and to cover both verdicts; what
each must be comes from the oracle alone (``status``), never from the tool's earlier answers.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import need, require_backend

need("fcl")
need("yourdfpy")
need("scipy")

BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))

import differential_arm as D  # noqa: E402

SEED = 1
MAX_RES = (16, 32, 64)

_ARM = None


def arm() -> D.Arm:
    global _ARM
    if _ARM is None:
        _ARM = D.Arm(D.UR5)
    return _ARM


def scene(i: int) -> D.Scene:
    return D.random_scene(arm(), np.random.default_rng([SEED, i]), i, MAX_RES)


def test_the_oracle_frames_are_yourdfpys():
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-3, 3, 6)
        base = np.eye(4)
        base[:3, :3] = D.rpy_matrix(rng.uniform(-1, 1, 3))
        a, b = arm().frames(q, base), arm().yourdfpy_frames(q, base)
        for k in a:
            assert np.allclose(a[k], b[k], atol=1e-12), k


def test_the_refined_distance_is_exact_on_a_tilted_rim():
    """The oracle's check of a reported contact re-measures fcl's distance by brute force (GJK was 8.4e-6 m
    off on the campaign's scene 10: a cylinder's rim near a voxel's edge). A tilted cylinder whose rim is 9.48
    mm over a wide box's top face: the brute force gives 9.48 mm, its lowest point's height."""
    g = D.Geom("cylinder", (0.045, 0.108), np.eye(4))
    F = np.eye(4)
    F[:3, :3] = D.rpy_matrix((0.4, 0.3, 0.2))
    below = g.support(F, np.array([0.0, 0.0, -1.0]))      # the rim's depth under the centre (F at the origin)
    F[:3, 3] = (0.0, 0.0, 0.1 + 0.00948 + below)
    d = D.refined_distance(g, F, np.array([-0.5, -0.5, 0.0]), np.array([0.5, 0.5, 0.1]))
    assert abs(d - 0.00948) < 1e-9, d


# (scene index, what the oracle must find on its path): picked from the seed-1 campaign
SCENES = [(1, "clear"), (13, "clear"), (2, "contact"), (16, "contact")]   # 16: the payload


@pytest.mark.parametrize("index,status", SCENES)
def test_campaign_scene(tmp_path, index, status):
    require_backend("explicit")
    sc = scene(index)
    rows = D.run_scene(arm(), sc, tmp_path, ["explicit"], timeout=60)
    assert rows[0]["oracle"] == status, rows[0]["oracle"]
    for r in rows:
        assert not r["problems"], r["problems"]
        assert r["verdict"] in ("safe", "unsafe", "unknown", "timeout"), r["verdict"]


@pytest.mark.slow   # about 75 s: the upper arm's cover is split to its limit first
def test_a_cover_that_cannot_be_split_below_the_inflation_is_settled_by_the_exact_shape(tmp_path):
    """Seed-1 scene 18: the oracle keeps the arm 1.09 mm from every SOLID voxel, but the upper arm's cover stays
    within the inflation of a ceiling until its 4,000 spheres are spent, and the motion cannot be cut below its
    tolerance: it was UNKNOWN ('within 0 mm of contact'). The exact shape, grown by the inflation, is shown
    clear there (a rigorous lower bound), so its spheres leave those poses: SAFE, as the oracle says."""
    require_backend("explicit")
    rows = D.run_scene(arm(), scene(18), tmp_path, ["explicit"], timeout=300)
    r = rows[0]
    assert r["oracle"] == "clear" and not r["problems"], (r["oracle"], r["problems"])
    assert r["verdict"] == "safe", r["reason"]
