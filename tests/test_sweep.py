"""`voxcegar sweep`: every Base <= Max cell in its own process, CSV, heatmap, timeouts, Dask."""

import csv
import sys

import numpy as np
import pytest

from conftest import EXAMPLES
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
        assert r["backend"] == "explicit" and r["encoding"] == "table" and r["scenario"] == "collision.toml"
        assert 0 < float(r["seconds"]) <= float(r["wall_s"])


def test_printed_matrix_looks_like_the_papers_tables(collision_sweep, capsys, tmp_path):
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
    slow = sweep.Cell(str(COLLISION), "explicit", "single", 2, 128, timeout=0.05)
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
    code = cli.main(["sweep", str(COLLISION), "--max", "128", "--base", "2", "--timeout-per-run", "0.05",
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
    distributed = pytest.importorskip("distributed", reason="the dask extra is not installed")
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0")
    yield cluster
    cluster.close()


def test_dask_path_gives_the_same_rows(local_cluster, tmp_path):
    cells = sweep.cells_for(NEAR, [2, 4], [4, 8], ["explicit"], ["single", "deep"], timeout=120)
    local = sweep.run_sweep(cells, jobs=2)
    seen = []
    dask = sweep.run_sweep(cells, scheduler=local_cluster.scheduler_address, progress=lambda d, t, r: seen.append(d))
    keys = ("backend", "refine", "base", "max", "status", "checks", "refinements", "length", "pose")
    assert [{k: r[k] for k in keys} for r in dask] == [{k: r[k] for k in keys} for r in local]
    assert sorted(seen) == list(range(1, len(cells) + 1))


def test_cli_with_scheduler(local_cluster, tmp_path):
    code = cli.main(["sweep", str(SAFE), "--max", "2,4", "--output", str(tmp_path), "--quiet",
                     "--scheduler", local_cluster.scheduler_address])
    assert code == 0
    rows = _read(tmp_path / "sweep_safe.csv")
    assert len(rows) == 2 and all(r["status"] == "safe" for r in rows)  # base 2: max 2 and max 4


def test_unreachable_scheduler_is_a_clear_error():
    pytest.importorskip("distributed", reason="the dask extra is not installed")
    cells = sweep.cells_for(SAFE, [2], [2], ["explicit"], ["single"], timeout=10)
    with pytest.raises(sweep.SweepError, match="cannot connect") as exc:
        sweep.run_sweep(cells, scheduler="tcp://127.0.0.1:9", connect_timeout=2)
    assert exc.value.kind == "plugin"  # the CLI maps it to exit 4
