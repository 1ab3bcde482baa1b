"""Compare the refinement strategies: checker runs, refinements and time per strategy, base and backend.

    python bench/bench_strategies.py [--scenario examples/pick_and_place/collision.toml] [--max 128]
                                     [--bases 2,4,8] [--backends explicit,nusmv,bmc]
                                     [--strategies single,all-at-pose,deep,deep-all] [--timeout 300]
                                     [--paper-mode]

Every row runs in this process with a fresh backend object (no exploration cache is shared between rows).
A backend that is not available here is reported and skipped. ``runs_saved`` is the share of checker runs
saved against ``single`` at the same base and backend; ``same_cex`` says whether verdict, counterexample
length and violating pose equal those of ``single``. Prints the table and writes CSV to bench/results/.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import sys
import time
from pathlib import Path

from _common import table  # bench/ is on sys.path when run as a script

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
COLS = ["backend", "base", "max", "refine", "verdict", "length", "pose", "checks", "refinements",
        "runs_saved", "same_cex", "check_s", "wall_s", "reason"]


def measure(problem, backend_name: str, refine: str, base: int, timeout: float, paper_mode: bool) -> dict:
    from voxcegar.core import plugins
    from voxcegar.core.loop import run

    cls = plugins.get_backend(backend_name)
    backend = cls()
    enc = plugins.get_encoding(cls.preferred_encoding)()
    t0 = time.perf_counter()
    out = run(problem, backend, plugins.get_refiner(refine)(), enc, base, timeout=timeout, paper_mode=paper_mode)
    cex = out.counterexample
    return {"backend": backend_name, "base": base, "max": problem.grid.resolution, "refine": refine,
            "verdict": out.verdict.value, "length": cex.length if cex else "", "pose": cex.pose if cex else "",
            "checks": len(out.iterations), "refinements": out.refinements,
            "check_s": round(sum(it.seconds for it in out.iterations), 2),
            "wall_s": round(time.perf_counter() - t0, 2), "reason": out.reason or ""}


def main() -> None:
    from voxcegar.core import plugins
    from voxcegar.core.loop import load_problem

    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default=str(ROOT / "examples" / "pick_and_place" / "collision.toml"))
    ap.add_argument("--max", type=int, default=128)
    ap.add_argument("--bases", default="2,4,8")
    ap.add_argument("--backends", default="explicit,nusmv,bmc")
    ap.add_argument("--strategies", default="single,all-at-pose,deep,deep-all")
    ap.add_argument("--timeout", type=float, default=300.0, help="per run, seconds")
    ap.add_argument("--paper-mode", action="store_true")
    args = ap.parse_args()

    problem = load_problem(args.scenario, args.max)
    strategies = [s.strip() for s in args.strategies.split(",")]
    if strategies[0] != "single":
        strategies = ["single"] + [s for s in strategies if s != "single"]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"{Path(args.scenario).name}, Max {args.max}, paper mode {args.paper_mode}", flush=True)
    rows: list[dict] = []
    for name in (b.strip() for b in args.backends.split(",")):
        try:
            plugins.get_backend(name)
        except plugins.PluginError as exc:
            print(f"skipped: {exc}", flush=True)
            continue
        for base in map(int, args.bases.split(",")):
            ref = None
            for refine in strategies:
                r = measure(problem, name, refine, base, args.timeout, args.paper_mode)
                if refine == "single":
                    ref = r
                if ref is not None and ref["verdict"] != "unknown" and r["verdict"] != "unknown":
                    r["runs_saved"] = f"{100 * (1 - r['checks'] / ref['checks']):.0f}%"
                    r["same_cex"] = "yes" if all(r[k] == ref[k] for k in ("verdict", "length", "pose")) else "NO"
                rows.append(r)
                print("  " + ", ".join(f"{k}={r.get(k, '')}" for k in COLS if r.get(k, "") != ""), flush=True)
    print(table(rows, "Refinement strategies", COLS))
    RESULTS.mkdir(parents=True, exist_ok=True)
    stem = f"strategies_{Path(args.scenario).stem}_max{args.max}{'_paper' if args.paper_mode else ''}"
    with open(RESULTS / f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {RESULTS / (stem + '.csv')}")


if __name__ == "__main__":
    sys.exit(main())
