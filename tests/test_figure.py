"""`verify --figure`: the evolution of the abstract grid in three panels (start, middle, final)."""

import dataclasses
import json
import re
import time
import tomllib

import pytest

from conftest import EXAMPLES, need
from voxcegar.core import cli, figure, plugins
from voxcegar.core.loop import run
from voxcegar.core.result import Verdict
from workflow import problem_for

mpimg = need("matplotlib.image")

PP = EXAMPLES / "pick_and_place"
COLLISION, SAFE = PP / "collision.toml", PP / "safe.toml"
SIZE = (int(figure.FIGSIZE[1] * figure.DPI), int(figure.FIGSIZE[0] * figure.DPI))  # rows, columns


def _run(path, base, max_res, refine="single"):
    problem = problem_for(path, max_res)
    b = plugins.get_backend("explicit")()
    o = run(problem, b, plugins.get_refiner(refine)(), plugins.get_encoding("table")(), base, snapshots=True)
    return problem, o


def _panels(img):
    """The three panel regions (left of the colour bar), RGB."""
    w = int(img.shape[1] * 0.9) // 3
    return [img[:, i * w:(i + 1) * w, :3] for i in range(3)]


def _fine(panel):
    """Pixels in the dark purple-blue of the finest Voxel-resolutions."""
    r, g, b = panel[..., 0], panel[..., 1], panel[..., 2]
    return int(((b > 0.4) & (r < 0.6) & (g < 0.25)).sum())


@pytest.fixture(scope="module")
def collision_png(tmp_path_factory):
    problem, o = _run(COLLISION, 4, 128)
    path = tmp_path_factory.mktemp("fig") / "evolution.png"
    t0 = time.perf_counter()
    figure.draw_evolution(problem, o, path)
    return path, time.perf_counter() - t0, o


def test_png_exists_has_the_size_and_is_not_blank(collision_png):
    path, seconds, o = collision_png
    assert o.verdict is Verdict.UNSAFE and len(o.snapshots) == len(o.iterations)
    img = mpimg.imread(path)
    assert img.shape[:2] == SIZE
    assert img[..., :3].std() > 0.05
    assert seconds < 10, f"drawing took {seconds:.1f} s at Max 128"


def test_panels_show_the_refinement(collision_png):
    path, _, o = collision_png
    start, middle, final = _panels(mpimg.imread(path))
    for p in (start, middle, final):
        assert p.std() > 0.05
        assert ((p[..., 0] > 0.8) & (p[..., 1] < 0.2) & (p[..., 2] < 0.2)).sum() > 50  # red: pose and hit voxel
    assert _fine(start) == 0  # Base 4 only
    assert _fine(final) > _fine(start) and _fine(final) > 20


def test_solid_leaves_of_a_snapshot_are_the_abstractions():
    problem, o = _run(COLLISION, 4, 64)
    a = o.abstraction
    values, leaf_res = o.snapshots[-1].export()
    got = {(r, tuple(map(int, i))) for r, idx in figure.solid_leaves(values, leaf_res) for i in idx}
    want = {(r, tuple(map(int, i))) for r, idx in a.leaves_by_level() for i in idx if a.pyramid[r][tuple(i)]}
    assert got == want
    assert figure.pick_snapshots(len(o.snapshots)) == [0, len(o.snapshots) // 2, len(o.snapshots) - 1]


def test_cli_verify_figure(tmp_path):
    out = tmp_path / "f.png"
    assert cli.main(["verify", str(COLLISION), "--max", "32", "--base", "2", "--figure", str(out), "--quiet"]) == 1
    img = mpimg.imread(out)
    assert img.shape[:2] == SIZE and img[..., :3].std() > 0.05


def test_safe_run_with_one_snapshot_draws_one_panel(tmp_path):
    problem, o = _run(SAFE, 2, 16)
    assert o.verdict is Verdict.SAFE and len(o.snapshots) == 1
    img = mpimg.imread(figure.draw_evolution(problem, o, tmp_path / "s.png"))
    assert img.shape[:2] == SIZE and img[..., :3].std() > 0.05


def test_no_snapshots_is_an_error(tmp_path):
    problem = problem_for(SAFE, 16)
    o = run(problem, plugins.get_backend("explicit")(), plugins.get_refiner("single")(),
            plugins.get_encoding("table")(), 2)
    with pytest.raises(ValueError, match="snapshots=True"):
        figure.draw_evolution(problem, o, tmp_path / "x.png")


# ------------------------------------------------------------------ names are data (issue 8, section 3)

HOSTILE = ["$x^$", "$\\frac{1}{$ and $$", "\\", "\\\\ \\n \\", "{}", "{0} {name} %s", "line one\nline two\r\n\tthree",
           "x" * 5000, "[/] [bold]b[/bold] :smile:", "a_b^c ~ # & % $$ \\textbf{no}"]


@pytest.fixture(scope="module")
def safe_run():
    return _run(SAFE, 2, 16)


def _captured_titles(monkeypatch):
    """Record the texts of every figure saved, after the real savefig ran (the PNG is really rendered)."""
    from matplotlib.figure import Figure
    seen = []
    real = Figure.savefig

    def savefig(self, *a, **kw):
        out = real(self, *a, **kw)
        seen.append([(t.get_text(), t.get_parse_math()) for t in self.texts]
                    + [(ax.get_title(), ax.title.get_parse_math()) for ax in self.axes])
        return out

    monkeypatch.setattr(Figure, "savefig", savefig)
    return seen


@pytest.mark.parametrize("name", HOSTILE, ids=range(len(HOSTILE)))
def test_hostile_scenario_names_render_as_typed(safe_run, name, tmp_path, monkeypatch):
    problem, o = safe_run
    seen = _captured_titles(monkeypatch)
    path = figure.draw_evolution(dataclasses.replace(problem, name=name), o, tmp_path / "n.png")
    img = mpimg.imread(path)
    assert img.shape[:2] == SIZE and img[..., :3].std() > 0.05
    [texts] = seen
    title = next(t for t, _ in texts if "evolution of the abstract grid" in t)
    shown = title.split(": evolution of the abstract grid")[0]
    one_line = " ".join(name.split())
    assert "\n" not in title and "\r" not in title and "\t" not in title
    if len(one_line) <= figure.NAME_LIMIT:
        assert shown == one_line  # every character as typed: $, \\, {} are not interpreted
    else:
        assert len(shown) == figure.NAME_LIMIT and shown.endswith("\u2026") and one_line.startswith(shown[:-1])
    assert all(parse is False for t, parse in texts if t)


def test_a_mathtext_name_really_breaks_a_default_title(tmp_path):
    """The control: with matplotlib's default text settings the first name is refused."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure()
    FigureCanvasAgg(fig)
    fig.suptitle(HOSTILE[0])
    with pytest.raises(ValueError):
        fig.savefig(tmp_path / "x.png")


def test_cli_verify_figure_with_a_mathtext_name(tmp_path):
    text = SAFE.read_text()
    name = "$x^$ \\ {} [/] :smile:\nsecond line"
    text = re.sub(r'^name = ".*"$', lambda _: f"name = {json.dumps(name)}", text, count=1, flags=re.M)
    text = text.replace('binvox = "cell.binvox"', f"binvox = {json.dumps(str(PP / 'cell.binvox'))}")
    scen = tmp_path / "named.toml"
    scen.write_text(text)
    assert tomllib.loads(text)["name"] == name
    out = tmp_path / "f.png"
    assert cli.main(["verify", str(scen), "--max", "16", "--base", "2", "--figure", str(out), "--quiet"]) == 0
    img = mpimg.imread(out)
    assert img.shape[:2] == SIZE and img[..., :3].std() > 0.05
