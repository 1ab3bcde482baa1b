"""`voxcegar sweep`: every Base <= Max cell in its own process, CSV, heatmap, timeouts, Dask."""

import csv
import json
import re
import subprocess
import sys
import time
import tomllib
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from conftest import EXAMPLES, need
from conftest import cli as run_cli
from voxcegar.core import cli, sweep
from workflow import verify

PP = EXAMPLES / "pick_and_place"
COLLISION, NEAR, SAFE = PP / "collision.toml", PP / "near_miss.toml", PP / "safe.toml"
SMALL = [2, 4, 8, 16]




def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def collision_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    code = cli.main(["sweep", str(COLLISION), "--max", "2,4,8,16", "--base", "2,4,8,16", "--refine", "single,deep",
                     "--jobs", "2", "--timeout-per-run", "120", "--output", str(out), "--quiet"])
    return code, out


def test_sweep_writes_csv_and_png(collision_sweep):
    code, out = collision_sweep
    assert code == 0
    assert (out / "sweep_collision.csv").is_file() and (out / "sweep_collision.png").is_file()


def test_csv_has_every_valid_cell_and_matches_direct_runs(collision_sweep):
    _, out = collision_sweep
    rows = _read(out / "sweep_collision.csv")
    assert set(rows[0]) == set(sweep.COLUMNS)
    want = {(r, b, m) for r in ("single", "deep") for m in SMALL for b in SMALL if b <= m}
    assert {(r["refine"], int(r["base"]), int(r["max"])) for r in rows} == want
    for r in rows:
        o = verify(COLLISION, base=int(r["base"]), max_res=int(r["max"]), refine=r["refine"])
        where = (r["refine"], r["base"], r["max"])
        assert r["status"] == r["verdict"] == o.verdict.value, where
        assert int(r["checks"]) == len(o.iterations), where
        assert int(r["refinements"]) == o.refinements, where
        assert int(r["length"]) == o.counterexample.length and int(r["pose"]) == o.counterexample.pose, where
        assert r["backend"] == "explicit" and r["encoding"] == "touched" and r["scenario"] == "collision.toml"
        assert 0 < float(r["seconds"]) <= float(r["wall_s"])


@pytest.mark.usefixtures("collision_sweep")
def test_printed_matrix_looks_like_the_papers_tables(capsys, tmp_path):
    code = cli.main(["sweep", str(SAFE), "--max", "2,4", "--base", "2,4", "--jobs", "2", "--output", str(tmp_path),
                     "--quiet"])
    text = capsys.readouterr().out
    assert code == 0
    assert "explicit, refine single" in text and "Max \\ Base" in text
    lines = [l for l in text.splitlines() if l.strip().startswith(("│", "|"))]
    two = next(l for l in lines if l.split("│")[1].strip() == "2")
    assert "(1) S" in two and "-" in two.split("│")[3]  # base 4 > max 2: no cell


def test_png_has_the_expected_size_and_is_not_blank(collision_sweep):
    import matplotlib.image as mpimg
    _, out = collision_sweep
    img = mpimg.imread(out / "sweep_collision.png")
    w, h = (int(v * sweep.DPI) for v in sweep.PANEL_INCHES)
    assert img.shape[:2] == (h, 2 * w)  # one panel per (backend, strategy)
    assert img[..., :3].std() > 0.1
    assert len(np.unique(img[..., :3].reshape(-1, 3), axis=0)) > 50


def test_timeout_cell_shows_as_such_and_the_sweep_goes_on(tmp_path):
    slow = sweep.Cell(str(COLLISION), "explicit", "single", 2, 128, timeout=0.001)
    fast = sweep.Cell(str(COLLISION), "explicit", "single", 8, 8, timeout=120)
    killed = sweep.Cell(str(COLLISION), "explicit", "single", 4, 16, timeout=0.01)
    rows = sweep.run_sweep([slow, fast], jobs=2)
    assert rows[0]["status"] == "timeout" and rows[0]["reason"].startswith("timeout after")
    assert rows[1]["status"] == "unsafe" and int(rows[1]["length"]) == verify(COLLISION, base=8, max_res=8)\
        .counterexample.length
    # a cell whose process does not answer in time is killed (no grace: even start-up is too slow)
    [k] = sweep.run_sweep([killed], grace=0.0)
    assert k["status"] == "timeout" and k["reason"].startswith("killed")
    assert sweep.cell_text(k) == "timeout"
    sweep.write_csv(rows + [k], tmp_path / "t.csv")
    sweep.write_heatmap(rows + [k], tmp_path / "t.png", "timeouts")
    assert [r["status"] for r in _read(tmp_path / "t.csv")].count("timeout") == 2


def test_cli_timeout_per_run(tmp_path, capsys):
    code = cli.main(["sweep", str(COLLISION), "--max", "128", "--base", "2", "--timeout-per-run", "0.001",
                     "--jobs", "1", "--output", str(tmp_path), "--quiet"])
    assert code == 0
    assert "timeout" in capsys.readouterr().out
    [row] = _read(tmp_path / "sweep_collision.csv")
    assert row["status"] == "timeout"


@pytest.mark.parametrize("argv,code,msg", [
    (["--base", "3"], 3, "not a power of two"),
    (["--max", "2,x"], 3, "comma-separated integers"),
    (["--max", "512"], 3, "512"),
    (["--max", "4", "--base", "8"], 3, "no pair"),
    (["--jobs", "0"], 3, "--jobs"),
    (["--timeout-per-run", "-1"], 3, "--timeout-per-run"),
    (["--backend", "no-such"], 4, "no-such"),
    (["--refine", "explicit"], 4, "refinement strategy"),
])
def test_bad_input_exit_codes(tmp_path, capsys, argv, code, msg):
    assert cli.main(["sweep", str(COLLISION), "--output", str(tmp_path / "o"), *argv]) == code
    err = capsys.readouterr().err
    assert msg in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_missing_dask_extra_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    assert cli.main(["sweep", str(SAFE), "--max", "2", "--output", str(tmp_path), "--scheduler",
                     "tcp://127.0.0.1:1"]) == 4
    assert "dask extra" in capsys.readouterr().err


@pytest.fixture(scope="module")
def local_cluster():
    distributed = need("distributed")
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0")
    yield cluster
    cluster.close()


def test_dask_path_gives_the_same_rows(local_cluster):
    cells = sweep.cells_for(NEAR, [2, 4], [4, 8], ["explicit"], ["single", "deep"], timeout=120)
    local = sweep.run_sweep(cells, jobs=2)
    seen = []
    dask = sweep.run_sweep(cells, scheduler=local_cluster.scheduler_address, progress=lambda d, *_: seen.append(d))
    keys = ("backend", "refine", "base", "max", "status", "checks", "refinements", "length", "pose")
    assert [{k: r[k] for k in keys} for r in dask] == [{k: r[k] for k in keys} for r in local]
    assert sorted(seen) == list(range(1, len(cells) + 1))


def test_cli_with_scheduler(local_cluster, tmp_path):
    code = cli.main(["sweep", str(SAFE), "--max", "2,4", "--output", str(tmp_path), "--quiet",
                     "--scheduler", local_cluster.scheduler_address])
    assert code == 0
    rows = _read(tmp_path / "sweep_safe.csv")
    assert sorted((int(r["base"]), int(r["max"])) for r in rows) == [(2, 2), (2, 4), (4, 4)]  # default bases 2, 4
    assert all(r["status"] == "safe" for r in rows)


def test_unreachable_scheduler_is_a_clear_error():
    need("distributed")
    cells = sweep.cells_for(SAFE, [2], [2], ["explicit"], ["single"], timeout=10)
    with pytest.raises(sweep.SweepError, match="cannot connect") as exc:
        sweep.run_sweep(cells, scheduler="tcp://127.0.0.1:9", connect_timeout=2)
    assert exc.value.kind == "plugin"  # the CLI maps it to exit 4


# ------------------------------------------------------------------ names are data (issue 8, section 3)

HOSTILE = {
    "markup": "[/] [bold]not bold[/bold] [link=x]y[/link] :smile:",
    "mathtext": "$x^$ and $\\frac{1}{$",
    "backslash-braces": "\\\\ \\ {} {{}} %s %(x)s",
    "newlines": "first line\nsecond line\r\nthird\ttab",
    "long": "a very long name " * 40,
}


def _scenario_named(folder: Path, name: str, *, file_name: str = "named.toml", max_res: int = 4) -> Path:
    """safe.toml under another name (and file name), its grid by absolute path, verify.max = ``max_res``."""
    text = SAFE.read_text()
    text = re.sub(r'^name = ".*"$', lambda _: f"name = {json.dumps(name)}", text, count=1, flags=re.M)
    text = text.replace('binvox = "cell.binvox"', f"binvox = {json.dumps(str(PP / 'cell.binvox'))}")
    text = re.sub(r"^max = 128$", f"max = {max_res}", text, flags=re.M)
    path = folder / file_name
    path.write_text(text)
    assert tomllib.loads(text)["name"] == name  # the file says exactly this name
    return path


@pytest.mark.parametrize("key", sorted(HOSTILE))
def test_hostile_names_render_in_tables_and_heatmap(key, tmp_path):
    """In-process: the rich tables and the heatmap take any name as text."""
    from rich.console import Console
    name = HOSTILE[key]
    rows = [dict(sweep._row(sweep.Cell("/x/s.toml", "explicit", "single", 2, 4, 10.0), status="safe",
                            verdict="safe", seconds=0.5, checks=1, refinements=0, wall_s=1.0))]
    console = Console(record=True, width=200, markup=False, emoji=False)
    for t in sweep.tables(rows, name):
        console.print(t)
    shown = console.export_text()
    first = name.split("\n")[0].split("\r")[0][:30]
    assert first.split()[0] in shown  # printed as typed, not swallowed as markup
    if key == "markup":
        assert "[/]" in shown and "[bold]" in shown and ":smile:" in shown
    path = sweep.write_heatmap(rows, tmp_path / "h.png", f"{name} ({name}.toml)")
    img = need("matplotlib.image").imread(path)
    assert img.shape[:2] == (int(sweep.PANEL_INCHES[1] * sweep.DPI), int(sweep.PANEL_INCHES[0] * sweep.DPI))


def test_mathtext_name_would_crash_matplotlib_without_the_fix(tmp_path):
    """The control for the test above: the mathtext name really is one matplotlib refuses to parse."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure()
    FigureCanvasAgg(fig)
    fig.suptitle(HOSTILE["mathtext"])
    with pytest.raises(ValueError):
        fig.savefig(tmp_path / "crash.png")


@pytest.mark.parametrize("key,file_name", [("markup", "[bold]b[\\bold] $x^$ :smile:.toml"), ("mathtext", "named.toml"),
                                           ("newlines", "named.toml"), ("long", "named.toml")])
def test_cli_sweep_with_a_hostile_name_writes_csv_and_png(key, file_name, tmp_path):
    """The whole command, a real process per cell: exit 0, the CSV and PNG written, the name printed as is.
    The scenario has verify.max = 4 and no --base / --max: the defaults give Max 2, 4 and Base 2, 4."""
    name = HOSTILE[key]
    scen = _scenario_named(tmp_path, name, file_name=file_name)
    out = tmp_path / "out"
    p = run_cli("sweep", scen, "--jobs", "2", "--output", out, "--quiet", timeout=300)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    stem = f"sweep_{Path(file_name).stem}"
    rows = _read(out / f"{stem}.csv")
    assert {(int(r["base"]), int(r["max"])) for r in rows} == {(2, 2), (2, 4), (4, 4)}
    assert all(r["status"] == "safe" for r in rows), rows
    assert rows[0]["scenario"] == file_name
    assert (out / f"{stem}.png").stat().st_size > 10_000
    if key == "markup":
        assert "[/] [bold]not bold[/bold]" in p.stdout and ":smile:" in p.stdout
    else:
        assert name.split()[0] in p.stdout
    assert f"{stem}.csv" in p.stdout and f"{stem}.png" in p.stdout


def test_max_alone_runs_every_base_up_to_it(tmp_path):
    """`--max 8` without --base: Base 2, 4 and 8 (every power of two up to the largest Max), not one cell."""
    assert cli.main(["sweep", str(SAFE), "--max", "8", "--jobs", "2", "--output", str(tmp_path), "--quiet"]) == 0
    rows = _read(tmp_path / "sweep_safe.csv")
    assert sorted((int(r["base"]), int(r["max"])) for r in rows) == [(2, 8), (4, 8), (8, 8)]
    assert all(r["status"] == "safe" for r in rows)


# ------------------------------------------------------------------ output folders are checked first

def test_output_through_a_file_is_exit_3_before_any_work(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    # the scenario does not exist: if the output were checked after loading, the error would be about it
    missing = tmp_path / "no-such-scenario.toml"
    for out in (afile / "sub", afile / "sub" / "deeper", afile):
        assert cli.main(["sweep", str(missing), "--output", str(out)]) == 3
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "--output" in err and "Traceback" not in err, err
        assert "no-such-scenario" not in err
    assert afile.read_text() == "not a folder"


def test_output_whose_csv_name_is_a_folder_is_exit_3(tmp_path, capsys):
    (tmp_path / "sweep_safe.csv").mkdir()
    assert cli.main(["sweep", str(SAFE), "--max", "2", "--output", str(tmp_path)]) == 3
    err = capsys.readouterr().err
    assert "sweep_safe.csv" in err and len(err.strip().splitlines()) == 1


def test_cli_output_through_a_file_as_a_process(tmp_path):
    (tmp_path / "afile").write_text("")
    t0 = time.perf_counter()
    p = run_cli("sweep", COLLISION, "--output", tmp_path / "afile" / "sub", timeout=120)
    assert p.returncode == 3, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "afile" in p.stderr and "Traceback" not in p.stderr
    assert p.stdout == "" and time.perf_counter() - t0 < 60


def test_a_new_output_folder_is_created(tmp_path):
    out = tmp_path / "a" / "b"
    assert cli.main(["sweep", str(SAFE), "--max", "2", "--output", str(out), "--quiet"]) == 0
    assert (out / "sweep_safe.csv").is_file()


# ------------------------------------------------------------------ cells run isolated

PLANTED = '''import pathlib
pathlib.Path(__file__).with_name("PLANTED_MODULE_RAN").write_text("the planted tomllib.py was imported")
raise ImportError("planted tomllib")
'''


def test_planted_module_in_the_working_directory_is_not_imported_by_cells(tmp_path):
    cwd = tmp_path / "work"
    cwd.mkdir()
    (cwd / "tomllib.py").write_text(PLANTED)
    marker = cwd / "PLANTED_MODULE_RAN"
    cell = sweep.Cell(str(SAFE), "explicit", "single", 2, 2, 60.0)
    # control: a child started the old way (`python -m`, no -I) from that folder does import it
    old = subprocess.run([sys.executable, "-m", "voxcegar.core.sweep", "--cell", json.dumps(asdict(cell))],
                         cwd=cwd, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert marker.is_file(), old.stderr
    marker.unlink()
    # the sweep, run from that folder: every cell finds voxcegar (editable install) and not the planted module
    p = run_cli("sweep", SAFE, "--max", "4", "--jobs", "2", "--output", tmp_path / "out", "--quiet", cwd=cwd)
    assert p.returncode == 0, p.stderr
    rows = _read(tmp_path / "out" / "sweep_safe.csv")
    assert sorted((int(r["base"]), int(r["max"])) for r in rows) == [(2, 4), (4, 4)]
    assert all(r["status"] == "safe" for r in rows), rows
    assert not marker.exists()


def test_cell_command_is_isolated(monkeypatch):
    seen = []
    real = subprocess.Popen

    def spy(cmd, *a, **kw):
        seen.append((cmd, kw))
        return real(cmd, *a, **kw)

    monkeypatch.setattr(sweep.subprocess, "Popen", spy)
    row = sweep.run_cell_isolated(sweep.Cell(str(SAFE), "explicit", "single", 2, 2, 60.0))
    assert row["status"] == "safe"
    [(cmd, kw)] = seen
    assert cmd[:4] == [sys.executable, "-I", "-m", "voxcegar.core.sweep"]
    assert kw.get("shell") in (None, False) and kw["start_new_session"] is True


def test_csv_is_written_before_anything_renders(tmp_path, monkeypatch, capsys):
    """A crash while drawing (any output step after the cells) leaves the results on disk."""
    def broken(*_args, **_kwargs):
        raise RuntimeError("the renderer broke")

    monkeypatch.setattr(sweep, "write_heatmap", broken)
    monkeypatch.setattr(sweep, "tables", broken)
    assert cli.main(["sweep", str(SAFE), "--max", "2", "--output", str(tmp_path), "--quiet"]) == 6
    assert "the renderer broke" in capsys.readouterr().err
    [row] = _read(tmp_path / "sweep_safe.csv")
    assert row["status"] == "safe" and (row["base"], row["max"]) == ("2", "2")
