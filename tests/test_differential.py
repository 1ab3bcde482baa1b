"""Differential test: every verdict against an exact, independent geometric oracle (tests/oracle.py).

The contract under test (issue 8):
- SAFE (exit 0) only when the continuous motion has no contact (exact: an exact tangent is contact);
- UNSAFE (exit 1) only with real contact (oracle margin <= 1e-9 m), and ``counterexample.contact`` real: on
  the motion, on the last step of the counterexample, within radius + clearance of a SOLID voxel, the first
  contact along that path;
- UNKNOWN (exit 2) rare and only near the boundary (|margin| <= 1 mm);
- ``[robot] clearance`` honoured, and echoed as the JSON top-level ``clearance``;
- every backend and strategy gives the same verdict.

Each promise is its own test, so a failure names the promise; the message lists the scenes (their files are
kept under pytest's tmp folder) with the oracle's margin.

The random set is seeded (deterministic): 150 scenes on explicit (workflow base 2 and direct), every tenth
also on bmc and nusmv with the strategies all-at-pose and deep.  ``bench/differential.py`` runs a larger set.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest

import oracle as O  # tests/ is on sys.path (no __init__.py: pytest's rootdir-relative import)

N_SCENES = 150
SEED = 20261215
SUBSET_EVERY = 10
TIMEOUT = 8.0

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "pick_and_place"


# --------------------------------------------------------------------------------------------------------
# hand-built adversarial scenes: one SOLID voxel [0.5, 0.5625]^3 in a 16^3 npy grid on [0, 1]^3


def _npy_scene(name, spheres, waypoints, *, step=0.01, clearance=None, kind="npy") -> O.Scene:
    h = 1 / 16
    if kind == "npy":
        arr = np.zeros((16, 16, 16), bool)
        arr[8, 8, 8] = True
        buf = io.BytesIO()
        np.save(buf, arr)
        files = {"grid.npy": buf.getvalue()}
        env = 'npy = "grid.npy"\ntranslate = [0.0, 0.0, 0.0]\nvoxel_size = 0.0625'
        full = arr
    else:  # one closed box exactly on voxel faces: SOLID 7..9 per axis (it touches voxels 7 and 9)
        box = ([0.5, 0.5, 0.5], [0.5625, 0.5625, 0.5625])
        files = {}
        env = ("boxes = [{min = [0.5, 0.5, 0.5], max = [0.5625, 0.5625, 0.5625]}]\n"
               "bounds = {min = [0.0, 0.0, 0.0], size = 1.0}\nresolution = 16")
        full = O.boxes_truth([box], [0.0, 0.0, 0.0], 1.0, 16)
    return O.Scene(name=name, kind=kind, res=16, max=16, origin=(0.0, 0.0, 0.0), h=h, truth_full=full,
                   spheres=spheres, clearance=clearance, step=step, segments={"s": waypoints}, start="s",
                   next=None, env_toml=env, files=files)


C = 0.53125  # the voxel's centre line
FACE = 0.5  # its x-min face
R4 = 0.04
R_DY = 0.0625  # dyadic radius: tangents are exact in binary

HAND = [
    # name, scene, expected verdict, expected oracle margin (None: do not check)
    ("static_1cm_from_face", _npy_scene("static 1 cm", [((0, 0, 0), R4)], [[FACE - R4 - 0.01, C, C]] * 2),
     "safe", 0.01),
    ("step10_keeps_5cm", _npy_scene("step 10, 5 cm", [((0, 0, 0), R4)],
                                    [[FACE - R4 - 0.05, 0.05, C], [FACE - R4 - 0.05, 0.95, C]], step=10.0),
     "safe", 0.05),
    ("gap_3mm_step_1cm", _npy_scene("3 mm", [((0, 0, 0), R4)],
                                    [[FACE - R4 - 0.003, 0.2, C], [FACE - R4 - 0.003, 0.8, C]]), "safe", 0.003),
    ("gap_5mm_step_1cm", _npy_scene("5 mm", [((0, 0, 0), R4)],
                                    [[FACE - R4 - 0.005, 0.2, C], [FACE - R4 - 0.005, 0.8, C]]), "safe", 0.005),
    ("tangent_static", _npy_scene("tangent static", [((0, 0, 0), R_DY)], [[FACE - R_DY, C, C]] * 2),
     "unsafe", 0.0),
    ("tangent_moving", _npy_scene("tangent moving", [((0, 0, 0), R_DY)],
                                  [[FACE - R_DY, 0.25, C], [FACE - R_DY, 0.75, C]], step=0.02), "unsafe", 0.0),
    ("tangent_between_poses", _npy_scene("tangent between poses", [((0, 0, 0), R_DY)],
                                         [[FACE - R_DY, 0.25, C], [FACE - R_DY, 0.8125, C]], step=10.0),
     "unsafe", 0.0),
    ("tangent_plus_1e-4", _npy_scene("tangent + 0.1 mm", [((0, 0, 0), R_DY)],
                                     [[FACE - R_DY - 1e-4, 0.25, C], [FACE - R_DY - 1e-4, 0.75, C]]), "safe", 1e-4),
    ("tangent_minus_1e-4", _npy_scene("tangent - 0.1 mm", [((0, 0, 0), R_DY)],
                                      [[FACE - R_DY + 1e-4, 0.25, C], [FACE - R_DY + 1e-4, 0.75, C]], step=10.0),
     "unsafe", -1e-4),
    ("offset_sphere_tangent", _npy_scene("offset sphere tangent", [((0, 0, 0), 0.03125), ((0.125, 0, 0), R_DY)],
                                         [[FACE - R_DY - 0.125, 0.25, C], [FACE - R_DY - 0.125, 0.75, C]]),
     "unsafe", 0.0),
    ("clearance_10mm_gap_5mm", _npy_scene("clearance 10 mm, gap 5 mm", [((0, 0, 0), R4)],
                                          [[FACE - R4 - 0.005, 0.2, C], [FACE - R4 - 0.005, 0.8, C]],
                                          clearance=0.01), "unsafe", -0.005),
    ("clearance_10mm_gap_12mm", _npy_scene("clearance 10 mm, gap 12 mm", [((0, 0, 0), R4)],
                                           [[FACE - R4 - 0.012, 0.2, C], [FACE - R4 - 0.012, 0.8, C]],
                                           clearance=0.01), "safe", 0.002),
    # closed boxes: a box exactly on voxel faces makes the voxels touching its min and its max face SOLID
    ("box_min_face_touch", _npy_scene("box min face", [((0, 0, 0), R_DY)],
                                      [[0.4375 - R_DY, C, C]] * 2, kind="boxes"), "unsafe", 0.0),
    ("box_max_face_touch", _npy_scene("box max face", [((0, 0, 0), R_DY)],
                                      [[0.625 + R_DY, C, C]] * 2, kind="boxes"), "unsafe", 0.0),
    ("box_min_face_clear", _npy_scene("box min face + 0.1 mm", [((0, 0, 0), R_DY)],
                                      [[0.4375 - R_DY - 1e-4, C, C]] * 2, kind="boxes"), "safe", 1e-4),
]


@pytest.mark.parametrize("mode", ["workflow", "direct"])
@pytest.mark.parametrize("name,scene,expected,margin", HAND, ids=[h[0] for h in HAND])
def test_hand_built(tmp_path, name, scene, expected, margin, mode):
    truth = scene.truth()
    mt = O.motion_margin(scene, truth)
    if margin is not None:  # the oracle itself agrees with the construction
        assert abs(mt.margin - margin) < 1e-9, (name, mt.margin)
        assert mt.contact == (expected == "unsafe")
    path = scene.write(tmp_path)
    code, rep, err = O.run_cli(path, base=2 if mode == "workflow" else 16, max_res=16, timeout=30)
    j = O.judge(scene, mt, truth, code, rep, err)
    assert rep is not None and rep["verdict"] == expected, \
        f"{name}: expected {expected}, got exit {code} ({err or (rep or {}).get('reason')}); oracle margin " \
        f"{mt.margin:.3g} m\n{scene.toml()}"
    assert j["kind"] == "ok", f"{name}: {j['problems']}\n{scene.toml()}"
    assert j["clearance_echo"], f"{name}: JSON clearance {rep.get('clearance', 'missing')!r} != {scene.c}"


@pytest.mark.parametrize("max_res", [32, 128])
def test_paper_example_contact_is_real(max_res):
    """The bundled example ends UNSAFE and its contact is a real first contact in an independent reading."""
    path = EXAMPLES / "collision.toml"
    scene = O.scene_from_file(path, max_res=max_res)
    truth = scene.truth()
    mt = O.motion_margin(scene, truth)
    assert mt.contact
    code, rep, err = O.run_cli(path, base=4, max_res=max_res, timeout=120)
    assert code == 1, err
    j = O.judge(scene, mt, truth, code, rep, err)
    assert j["kind"] == "ok", j["problems"]


# --------------------------------------------------------------------------------------------------------
# the random differential set


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    from conftest import need
    need("trimesh")
    folder = tmp_path_factory.mktemp("differential")
    rows, scenes = O.campaign(N_SCENES, SEED, folder, subset_every=SUBSET_EVERY, max_res=(4, 8, 16),
                              timeout=TIMEOUT)
    return rows, scenes


def _show(rows, n=8) -> str:
    out = []
    for r in rows[:n]:
        out.append(f"  scene {r['scene']} ({r['tags']}; {r['backend']} {r['refine']} base {r['base']} max "
                   f"{r['max']}): margin {r['margin']:.3g} m; {'; '.join(r['problems'][:3])}  [{r['path']}]")
    more = f"\n  ... and {len(rows) - n} more" if len(rows) > n else ""
    return "\n".join(out) + more


@pytest.mark.slow
def test_no_wrong_safe(campaign):
    rows, _ = campaign
    bad = [r for r in rows if r["kind"] == "unsound"]
    assert not bad, f"SAFE although the motion is in contact ({len(bad)} runs):\n{_show(bad)}"


@pytest.mark.slow
def test_unsafe_only_with_contact(campaign):
    rows, _ = campaign
    bad = [r for r in rows if r["kind"] == "unsafe_no_contact"]
    assert not bad, f"UNSAFE although the motion keeps clear ({len(bad)} runs):\n{_show(bad)}"


@pytest.mark.slow
def test_contact_report_is_real(campaign):
    rows, _ = campaign
    bad = [r for r in rows if r["kind"] == "bad_contact"]
    assert not bad, f"UNSAFE with a counterexample.contact that is missing or not a real first contact " \
                    f"({len(bad)} runs):\n{_show(bad)}"


@pytest.mark.slow
def test_contact_fields_consistent(campaign):
    rows, _ = campaign
    bad = [dict(r, problems=r["fields"]) for r in rows if r.get("fields")
           and not all("step's depth" in f for f in r["fields"])]
    assert not bad, f"contact.penetration / distance inconsistent with the position ({len(bad)} runs):\n{_show(bad)}"


@pytest.mark.slow
def test_unknown_rare_and_near_the_boundary(campaign):
    rows, _ = campaign
    unk = [r for r in rows if r["kind"] in ("unknown", "unknown_far")]
    far = [r for r in unk if r["kind"] == "unknown_far"]
    assert not far, f"UNKNOWN far from the boundary (|margin| > {O.UNKNOWN_NEAR} m, {len(far)} runs):\n{_show(far)}"
    assert len(unk) <= max(2, 0.03 * len(rows)), f"too many UNKNOWN ({len(unk)} of {len(rows)}):\n{_show(unk)}"


@pytest.mark.slow
def test_no_errors(campaign):
    rows, _ = campaign
    bad = [r for r in rows if r["kind"] == "error"]
    assert not bad, f"runs that ended in an error ({len(bad)}):\n{_show(bad)}"


@pytest.mark.slow
def test_clearance_echoed(campaign):
    rows, _ = campaign
    bad = [r for r in rows if r["clearance_echo"] is False]
    assert not bad, f"JSON clearance does not echo [robot] clearance ({len(bad)} runs):\n{_show(bad)}"


@pytest.mark.slow
def test_backends_agree(campaign):
    rows, _ = campaign
    dis = O.disagreements(rows)
    bad = [r for r in rows if r["scene"] in dis]
    assert not dis, f"backends / strategies disagree (SAFE vs UNSAFE) on scenes {dis}:\n" + "\n".join(
        f"  scene {r['scene']} {r['backend']} {r['refine']} base {r['base']}: {r['verdict']}" for r in bad[:20])


@pytest.mark.slow
def test_campaign_covers_the_space(campaign):
    """The generator produced what the differential set promises (guards against a silently narrow set)."""
    rows, scenes = campaign
    tags = " ".join(s.tags.__str__() for s in scenes)
    for t in ("boxes", "npy", "binvox", "mesh", "branch", "clearance", "long-step", "static-seg", "graze+0",
              "graze-", "spheres-form", "padded"):
        assert t in tags, t
    assert sum(r["contact"] for r in rows) >= 0.2 * len(rows)
    assert sum(not r["contact"] for r in rows) >= 0.2 * len(rows)
    assert math.isfinite(sum(r["margin"] for r in rows))


def test_oracle_self_check():
    """The oracle's closed form never exceeds a dense sampling of the motion, and float agrees with exact."""
    rng = np.random.default_rng(3)
    ts = np.linspace(0, 1, 5001)
    for it in range(100):
        a = rng.uniform(-1, 1, 3)
        b = a + rng.uniform(-1, 1, 3) * rng.choice([0, 0.01, 1])
        lo = rng.uniform(-1, 1, (4, 3))
        hi = lo + rng.uniform(0, 0.5, (4, 3))
        f, _ = O.piece_min_sq_float(a, b, lo, hi)
        p = a[None] + ts[:, None] * (b - a)[None]
        for k in range(4):
            g = np.maximum(np.maximum(lo[k] - p, 0), p - hi[k])
            assert f[k] <= (g * g).sum(1).min() + 1e-14
            if it < 25:
                e = O.piece_min_sq_exact(a.tolist(), b.tolist(), lo[k].tolist(), hi[k].tolist())
                assert abs(float(e) - f[k]) <= 1e-14
