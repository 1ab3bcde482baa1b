"""Benchmark the nusmv backend on the pick-and-place scenarios (tables I and II of the paper).

Rows:
  * table I    collision.toml, direct runs (Base = Max) at Max 2 .. 128
  * table II   collision.toml, the workflow at Max 128 from Base 2 .. 64
  * near miss  near_miss.toml, Max 64 and 128, Base 2 .. Max
  * safe       safe.toml, Max 64 and 128, Base 2 .. Max
each for every encoding given (default: flat, boxes). Per run: verdict, counterexample
length, checks, refinements, wall time, checker time per check (mean and max), largest
SMV model text, leaves of the final abstraction, peak memory of the checker process.

A run that hits the time limit (or the checker memory limit) ends as UNKNOWN and is
reported with its limit; larger runs of the same series are then skipped (they only
grow). Prints a table and writes CSV to bench/results/.

    .venv/bin/python bench/bench_smv.py [--timeout 300] [--memory-mb 8000]
        [--encodings flat,boxes] [--tables I,II,near,safe] [--quick]
"""

from __future__ import annotations

import argparse
import datetime as _dt
import statistics
import sys
import time
from pathlib import Path

from _common import paper_series, run_series  # bench/ is on sys.path when run as a script
from voxcegar.core import plugins
from voxcegar.core.loop import run, load_problem

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "pick_and_place"
RESULTS = ROOT / "bench" / "results"
FIELDS = ["table", "scenario", "encoding", "base", "max", "verdict", "length", "checks", "refinements",
          "wall_s", "checker_s_mean", "checker_s_max", "checker_s_total", "model_bytes_max", "leaves",
          "leaves_in_model_max", "peak_mb", "note"]


def series(tables: list[str], quick: bool) -> list[tuple[str, str, list[tuple[int, int]]]]:
    """(table, scenario file, [(base, max), ...] in growing order)."""
    return paper_series(tables, quick, (("near", "near_miss.toml"), ("safe", "safe.toml")))


def one(scen_path: Path, encoding: str, base: int, mx: int, timeout: float, memory_mb: int,
        cache: dict) -> dict:
    key = (scen_path, mx)
    if key not in cache:
        cache[key] = load_problem(scen_path, mx)
    problem = cache[key]
    backend = plugins.get_backend("nusmv")(memory_mb=memory_mb)
    refiner = plugins.get_refiner("single")()
    enc = plugins.get_encoding(encoding)()
    t0 = time.perf_counter()
    out = run(problem, backend, refiner, enc, base, timeout=timeout)
    wall = time.perf_counter() - t0
    its = out.iterations
    chk = [float(i.stats.get("checker_seconds", 0.0)) for i in its if i.stats]
    row = {
        "verdict": out.verdict.value, "length": out.counterexample.length if out.counterexample else "",
        "checks": len(its), "refinements": out.refinements, "wall_s": round(wall, 3),
        "checker_s_mean": round(statistics.mean(chk), 3) if chk else "",
        "checker_s_max": round(max(chk), 3) if chk else "",
        "checker_s_total": round(sum(chk), 3) if chk else "",
        "model_bytes_max": max((int(i.stats.get("model_bytes", 0)) for i in its), default=0),
        "leaves": its[-1].leaves if its else "",
        "leaves_in_model_max": max((i.leaves_in_model for i in its), default=0),
        "peak_mb": max((float(i.stats.get("peak_memory_mb", 0.0)) for i in its), default=0.0),
        "note": (out.reason or "")[:120].replace("\n", " "),
    }
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timeout", type=float, default=300.0, help="per run, seconds (default 300)")
    ap.add_argument("--memory-mb", type=int, default=8000, help="checker address-space limit (default 8000)")
    ap.add_argument("--encodings", default="flat,boxes")
    ap.add_argument("--tables", default="I,II,near,safe")
    ap.add_argument("--quick", action="store_true", help="Max 64 only")
    ap.add_argument("--out", type=Path, default=None, help="CSV path (default bench/results/smv-<time>.csv)")
    args = ap.parse_args(argv)
    ok, detail = plugins.get_backend("nusmv").availability()
    print(f"nusmv: {detail}", file=sys.stderr)
    out_path = args.out or RESULTS / f"smv-{_dt.datetime.now():%Y%m%d-%H%M%S}.csv"
    cache: dict = {}
    runs = [({"table": t, "scenario": scen, "encoding": enc}, points)
            for t, scen, points in series(args.tables.split(","), args.quick) for enc in args.encodings.split(",")]
    run_series(runs, lambda head, base, mx: one(EXAMPLES / head["scenario"], head["encoding"], base, mx,
                                                args.timeout, args.memory_mb, cache),
               # only the direct series grows monotonically with the step; in a workflow series a
               # larger Base means larger first models, so stop there too
               lambda row: f"after Base {row['base']} / Max {row['max']} ended unknown"
               if row["verdict"] == "unknown" else None,
               out_path, FIELDS, COLS, HEADERS, "nusmv, pick and place")
    return 0


COLS = ["table", "scenario", "encoding", "base", "max", "verdict", "length", "checks", "wall_s",
        "checker_s_mean", "model_bytes_max", "leaves", "peak_mb"]
HEADERS = ["tbl", "scenario", "enc", "base", "max", "verdict", "len", "checks", "wall s", "chk s/it",
           "text B", "leaves", "peak MB"]


if __name__ == "__main__":
    sys.exit(main())
