"""Benchmark the bmc backend on the pick-and-place scenarios (tables I and II of the paper).

Rows:
  * table I    collision.toml, direct runs (Base = Max) at Max 2 .. 128
  * table II   collision.toml, the workflow at Max 128 from Base 2 .. 64
  * safe       safe.toml at Max 64 and 128: the workflow from Base 2 and the direct run
Per run: verdict, proof kind and the k it closed at, counterexample length (and the
explicit backend's, as the reference), checks, refinements, wall time, solver time
and solver calls summed over the checks, the deepest depth reached.

A run that hits the time limit ends UNKNOWN with its limit; larger direct runs are
then skipped. Prints a table and writes CSV to bench/results/.

    .venv/bin/python bench/bench_bmc.py [--timeout 300] [--solver z3] [--tables I,II,safe]
        [--quick] [--no-reference] [-o search=doubling]
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
import time
from pathlib import Path

from _common import paper_series, run_series  # bench/ is on sys.path when run as a script
from voxcegar.core import plugins
from voxcegar.core.loop import run, load_problem

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "pick_and_place"
RESULTS = ROOT / "bench" / "results"
FIELDS = ["table", "scenario", "solver", "base", "max", "verdict", "proof", "k", "length", "explicit_length",
          "checks", "refinements", "wall_s", "solver_s", "solver_calls", "depth_max", "explicit_wall_s",
          "note"]


def series(tables: list[str], quick: bool) -> list[tuple[str, str, list[tuple[int, int]]]]:
    """(table, scenario file, [(base, max), ...] in growing order); safe: from Base 2 and direct."""
    return paper_series(tables, quick, (("safe", "safe.toml"),), extra_bases=(2, 0))


def _problem(scen_path: Path, mx: int, cache: dict):
    key = (scen_path, mx)
    if key not in cache:
        cache[key] = load_problem(scen_path, mx)
    return cache[key]


def one(scen_path: Path, base: int, mx: int, timeout: float, opts: dict, reference: bool,
        cache: dict) -> dict:
    problem = _problem(scen_path, mx, cache)
    backend_cls = plugins.get_backend("bmc")
    backend = backend_cls(**opts)
    enc = plugins.get_encoding(backend_cls.preferred_encoding)()
    t0 = time.perf_counter()
    out = run(problem, backend, plugins.get_refiner("single")(), enc, base, timeout=timeout)
    wall = time.perf_counter() - t0
    its = out.iterations
    last = its[-1].stats if its else {}
    row = {
        "verdict": out.verdict.value, "proof": out.proof or "",
        "k": last.get("k", "") if out.proof else "",
        "length": out.counterexample.length if out.counterexample and out.verdict.value == "unsafe" else "",
        "checks": len(its), "refinements": out.refinements, "wall_s": round(wall, 3),
        "solver_s": round(sum(float(i.stats.get("solver_seconds", 0.0)) for i in its), 3),
        "solver_calls": sum(int(i.stats.get("solver_calls", 0)) for i in its),
        "depth_max": max((int(i.stats.get("depth", 0)) for i in its), default=0),
        "note": (out.reason or "")[:120].replace("\n", " "),
    }
    if reference:
        ex = plugins.get_backend("explicit")()
        t1 = time.perf_counter()
        ref = run(problem, ex, plugins.get_refiner("single")(),
                  plugins.get_encoding(type(ex).preferred_encoding)(), base, timeout=timeout)
        row["explicit_wall_s"] = round(time.perf_counter() - t1, 3)
        row["explicit_length"] = ref.counterexample.length if ref.verdict.value == "unsafe" else ref.verdict.value
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timeout", type=float, default=300.0, help="per run, seconds (default 300)")
    ap.add_argument("--solver", default="z3")
    ap.add_argument("--tables", default="I,II,safe")
    ap.add_argument("--quick", action="store_true", help="Max 64 only")
    ap.add_argument("--no-reference", action="store_true", help="do not run explicit for the reference length")
    ap.add_argument("--option", "-o", action="append", default=[], metavar="KEY=VALUE", help="backend option")
    ap.add_argument("--out", type=Path, default=None, help="CSV path (default bench/results/bmc-<time>.csv)")
    args = ap.parse_args(argv)
    opts = dict(o.split("=", 1) for o in args.option)
    opts["solver"] = args.solver
    ok, detail = plugins.get_backend("bmc").availability()
    print(f"bmc: {detail}; options {opts}", file=sys.stderr)
    out_path = args.out or RESULTS / f"bmc-{_dt.datetime.now():%Y%m%d-%H%M%S}.csv"
    cache: dict = {}
    runs = [({"table": t, "scenario": scen, "solver": args.solver}, points)
            for t, scen, points in series(args.tables.split(","), args.quick)]
    run_series(runs, lambda head, base, mx: one(EXAMPLES / head["scenario"], base, mx, args.timeout, opts,
                                                not args.no_reference, cache),
               # only the direct series grows monotonically with the step
               lambda row: f"after Max {row['max']} ended unknown" if row["verdict"] == "unknown"
               and row["table"] == "I" else None,
               out_path, FIELDS, COLS, HEADERS, f"bmc ({args.solver}), pick and place")
    return 0


COLS = ["table", "scenario", "base", "max", "verdict", "proof", "k", "length", "explicit_length", "checks",
        "refinements", "wall_s", "solver_s", "solver_calls", "depth_max", "explicit_wall_s"]
HEADERS = ["tbl", "scenario", "base", "max", "verdict", "proof", "k", "len", "expl len", "checks", "refs",
           "wall s", "solver s", "calls", "depth", "expl s"]


if __name__ == "__main__":
    sys.exit(main())
