"""The UR5 cell examples (examples/ur5_cell): every backend gives the same verdict, run and contact.

The collision and the safe cycle are checked at coarse Max resolutions so that every backend runs in seconds;
the near miss only exists at its own Max 256 (4 mm above the rim: coarser voxels swallow it), where `explicit`
(about 10 s) and `nusmv` (about 45 s) answer within a test's time; `bmc` takes minutes (see README, Status).
Expected values come from the geometry of the scene (the carried part crosses the middle tray's rim at the
height of the pick; lifted to 0.98 m it clears every rim), not from a previous run."""

from __future__ import annotations

import html
from pathlib import Path

import pytest

from conftest import cli, need, require_backend
from workflow import verify
from voxcegar.core.result import Verdict

HERE = Path(__file__).resolve().parents[1] / "examples" / "ur5_cell"
BACKENDS = ["explicit", "bmc", "nusmv"]


@pytest.fixture(autouse=True)
def _arm_extra():
    need("yourdfpy")
    need("trimesh")


def _run(name, backend, max_res):
    require_backend(backend)
    return verify(HERE / name, base=4, max_res=max_res, backend=backend, encoding="touched")


@pytest.mark.parametrize("backend", BACKENDS)
def test_collision_the_carried_part_hits_the_middle_tray_rim(backend):
    out = _run("collision.toml", backend, 32)
    assert out.verdict is Verdict.UNSAFE
    c = out.contact
    assert c.part == "part"                                 # the payload, not a link
    # the middle tray spans x 0.603..0.903, y 0.553..0.853, its rims rise to 0.793 m
    lo, hi = out.abstraction.grid.box_of(c.voxel)
    assert 0.55 <= lo[0] <= 0.91 and 0.5 <= lo[1] <= 0.86 and hi[2] <= 0.85
    assert out.counterexample.steps[-1]["segment"] == "to_place"


def test_collision_every_backend_gives_the_same_run_and_contact():
    runs = {}
    for b in BACKENDS:
        try:
            runs[b] = _run("collision.toml", b, 32)
        except pytest.skip.Exception:
            continue
    ref = runs["explicit"]
    for b, out in runs.items():
        assert out.counterexample.length == ref.counterexample.length, b
        assert out.contact.voxel == ref.contact.voxel, b


@pytest.mark.parametrize("backend", BACKENDS)
def test_safe_cycle_is_proved(backend):
    out = _run("safe.toml", backend, 64)
    assert out.verdict is Verdict.SAFE, out.reason
    assert out.proof


def test_the_html_report_draws_the_arm_at_its_contact(tmp_path):
    """The report of an arm's collision is written (its cover as refined, at the contact) and names the part."""
    page = tmp_path / "r.html"
    r = cli("verify", HERE / "collision.toml", "--max", 32, "--report", page, "--quiet")
    assert r.returncode == 1, r.stderr
    text = html.unescape(page.read_text())
    assert "arm's spheres at the contact" in text and "link 'part'" in text


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["explicit", "nusmv"])
def test_near_miss_is_proved_at_its_own_max_256(backend):
    # lifted so that the carried part passes 4.1 mm above the middle tray's rim (make_scenarios.py, measured
    # with the exact shapes): SAFE at 256, where a voxel is 6.25 mm (nusmv: about 45 s; bmc: see README)
    out = _run("near_miss.toml", backend, 256)
    assert out.verdict is Verdict.SAFE, out.reason
    assert out.proof
