"""The HTML report (--report): built from a real run, opened in a real headless Chromium.

The browser checks: the page renders (WebGL canvas, not blank: pixels of the screenshot), the verdict text is
in the page, no network request was made (DevTools Network events, the page's resource timing, CSP
violations), no console error, and hostile names stay text. Chromium absent: skip with the reason (a
failure under CI=true, where .ci/run installs it). ``VOXCEGAR_UPDATE_SCREENSHOT=1`` also writes the
README's screenshot (docs/report.png) from the collision example's page.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from conftest import cli, EXAMPLES, missing, need

PP = EXAMPLES / "pick_and_place"
ROOT = Path(__file__).resolve().parents[1]
HOSTILE = "</script><img src=x onerror=\"document.body.setAttribute('data-pwned','1')\">'\"&amp; <b>"


def browser():
    from browser import Browser, chromium
    if chromium() is None:
        missing("chromium not found: apt-get install chromium (.ci/run installs it)")
    return Browser(timeout=120)


@pytest.fixture(scope="module")
def collision(tmp_path_factory):
    d = tmp_path_factory.mktemp("collision")
    p = cli("verify", PP / "collision.toml", "--backend", "explicit", "--base", 4, "--max", 128,
            "--report", d / "report.html", "--json", d / "report.json")
    assert p.returncode == 1, p.stderr
    assert f"wrote {d / 'report.html'}" in p.stderr
    return d / "report.html", json.loads((d / "report.json").read_text())


def hostile_scenario(folder: Path) -> Path:
    q = json.dumps(HOSTILE)  # a TOML basic string is a JSON string
    text = f"""name = {q}
[environment]
boxes = [{{min = [0.4, 0.0, 0.0], max = [0.6, 1.0, 0.5], name = {q}}}]
bounds = {{min = [0, 0, 0], size = 1.0}}
resolution = 32
[robot]
radius = 0.05
[motion]
step = 0.02
[[motion.segment]]
name = {q}
waypoints = [[0.1, 0.5, 0.3], [0.9, 0.5, 0.3]]
"""
    f = folder / "hostile.toml"
    f.write_text(text)
    return f


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    f = hostile_scenario(d)
    p = cli("verify", f, "--report", d / "report.html", "--json", d / "report.json")
    assert p.returncode == 1, p.stdout + p.stderr
    return d / "report.html", json.loads((d / "report.json").read_text())


# ----------------------------------------------------------------------------------------- without a browser

def test_merge_boxes_covers_exactly():
    from voxcegar.core.html import merge_boxes
    rng = np.random.default_rng(3)
    for density in (0.05, 0.5, 0.95):
        occ = rng.random((9, 7, 11)) < density
        boxes = merge_boxes(occ)
        cover = np.zeros(occ.shape, dtype=int)
        for lo, hi in boxes:
            cover[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] += 1
        assert (cover == occ).all()  # every SOLID voxel once, nothing else
    assert len(merge_boxes(np.ones((8, 8, 8), dtype=bool))) == 1
    assert len(merge_boxes(np.zeros((4, 4, 4), dtype=bool))) == 0


def test_page_is_self_contained_and_escapes_names(hostile):
    page = hostile[0].read_text(encoding="utf-8")
    assert "http://" not in page.split("<script>", 1)[0] and "src=\"http" not in page
    assert "<img" not in page.lower().replace("&lt;img", "")  # the name's tag only as text
    assert HOSTILE not in page  # never raw
    assert "default-src 'none'" in page
    assert page.count("<script") == 4  # probe, the JSON data, plotly, the drawing: nothing injected


def test_vendored_plotly_js_is_the_npm_bundle_and_is_package_data():
    import hashlib
    import tomllib
    from voxcegar.core.html import ASSETS, PLOTLY_JS, PLOTLY_JS_VERSION
    sums = dict(line.split()[::-1] for line in (ASSETS / "SHA256SUMS").read_text().splitlines())
    for name in ("plotly-gl3d.min.js", "LICENSE"):
        assert hashlib.sha256((ASSETS / name).read_bytes()).hexdigest() == sums[name], name
    head = PLOTLY_JS.read_text(encoding="utf-8")[:200]
    assert f"plotly.js (gl3d - minified) v{PLOTLY_JS_VERSION}" in head
    assert PLOTLY_JS_VERSION in (ASSETS / "README.md").read_text()
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert "assets/plotly-gl3d.min.js" in data["voxcegar.core"] and "assets/LICENSE" in data["voxcegar.core"]


def test_report_path_is_checked_before_work(tmp_path):
    # the output folder is checked before any work, as for --json
    p = cli("verify", PP / "collision.toml", "--report", tmp_path / "nope" / "r.html")
    assert p.returncode == 3 and "--report" in p.stderr and "Traceback" not in p.stderr


# ---------------------------------------------------------------------------------------------- in Chromium

def _pixels(png: Path, rect: dict) -> np.ndarray:
    Image = need("PIL.Image")
    img = np.asarray(Image.open(png).convert("RGB"))
    x0, y0 = int(rect["left"]), int(rect["top"])
    return img[y0:y0 + int(rect["height"]), x0:x0 + int(rect["width"])]


def test_collision_report_renders_offline_in_chromium(collision, tmp_path):
    path, report = collision
    with browser() as b:
        page = b.open(path, 1280, 900, wait=90)
        data = page.eval("JSON.stringify(document.body.dataset)")
        assert page.state == "1", data
        d = json.loads(data)
        assert d["webgl"] == "yes" and d["canvas"] != "none"
        # offline: the page's own file is the only request; no resource fetched, no CSP violation, no error
        assert page.requests() == [path.resolve().as_uri()]
        assert d["resources"] == "0" and "cspViolations" not in d and "errors" not in d, d
        assert page.console_errors() == []
        verdict = page.eval("document.getElementById('verdict').textContent")
        assert verdict.startswith("UNSAFE") and "'to_place_large'" in verdict and "0.111 m along it" in verdict
        text = page.eval("document.body.innerText")
        for needle in ("Iterations", "OR-pooling", "Versions", "plotly", "explicit"):
            assert needle in text
        assert page.eval("document.querySelectorAll('table tr').length") > len(report["iterations"])
        rect = page.eval("JSON.parse(JSON.stringify(document.getElementById('plot').getBoundingClientRect()))")
        shot = page.screenshot(tmp_path / "report.png")
        px = _pixels(shot, rect)
        assert px.shape[0] > 300 and px.shape[1] > 600
        not_white = (px < 245).any(axis=2)
        assert not_white.mean() > 0.05  # a drawn scene, not a blank canvas
        assert len(np.unique(px.reshape(-1, 3) // 16, axis=0)) > 30  # shading, not a flat fill
        red = (px[..., 0] > 200) & (px[..., 1] < 90) & (px[..., 2] < 90)
        assert red.sum() > 20  # the counterexample run / contacted voxel
        # the slider's last step shows the abstraction of the last check: the picture changes
        page.eval("(function(){var gd=document.getElementById('plot');var s=gd.layout.sliders[0].steps;"
                  "var last=s[s.length-1];Plotly.restyle(gd,last.args[0]);return s.length;})()")
        b.pump(3.0)
        shot2 = page.screenshot(tmp_path / "report_last.png")
        px2 = _pixels(shot2, rect)
        assert (np.abs(px2.astype(int) - px.astype(int)).sum(axis=2) > 30).mean() > 0.01
        if os.environ.get("VOXCEGAR_UPDATE_SCREENSHOT"):
            Image = need("PIL.Image")
            Image.open(shot).convert("RGB").quantize(colors=96).save(ROOT / "docs" / "report.png", optimize=True)


def test_hostile_names_stay_text_in_chromium(hostile):
    path, report = hostile
    with browser() as b:
        page = b.open(path, 1000, 700, wait=90)
        d = json.loads(page.eval("JSON.stringify(document.body.dataset)"))
        assert page.state == "1", d
        assert "pwned" not in d and page.eval("document.images.length") == 0
        assert page.eval("document.title").startswith(f"voxcegar: {HOSTILE}")
        assert HOSTILE in page.eval("document.body.innerText")
        assert "cspViolations" not in d and "errors" not in d, d
        assert page.requests() == [path.resolve().as_uri()]
        assert page.console_errors() == []
