"""Reproduce the paper's tables I and II for one backend, and time the grid pipeline.

    python bench/bench_workflow.py [--backend explicit] [--scenario examples/pick_and_place/collision.toml]
                                   [--encoding NAME] [--refine single] [--timeout 600]

Table I: direct runs (base = max) at Max 2..128. Table II: the workflow at Max 128 from Base 2..64.
Each row runs in a fresh process so that its peak memory (ru_maxrss) is its own. Prints the tables and
writes CSV to bench/results/. Also: reading a 512^3 binvox and building its pyramid (time, peak memory).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import table  # bench/ is on sys.path when run as a script

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"


def _hwm_mb() -> float:
    """Peak resident memory of this process image, MB (VmHWM; ru_maxrss would include the parent's)."""
    with open("/proc/self/status") as f:
        return int(next(l for l in f if l.startswith("VmHWM")).split()[1]) / 1024


def row(args: argparse.Namespace) -> dict:
    """One configuration, in this process."""
    from voxcegar.core import plugins
    from voxcegar.core.loop import run, load_problem

    t0 = time.perf_counter()
    problem = load_problem(args.scenario, args.max)
    cls = plugins.get_backend(args.backend)
    backend = cls()
    enc = plugins.get_encoding(args.encoding or cls.preferred_encoding)()
    out = run(problem, backend, plugins.get_refiner(args.refine)(), enc, args.base, timeout=args.timeout)
    cex = out.counterexample
    return {"backend": args.backend, "encoding": enc.name, "refine": args.refine, "base": args.base,
            "max": args.max, "verdict": out.verdict.value, "length": cex.length if cex else "",
            "pose": cex.pose if cex else "", "checks": len(out.iterations), "refinements": out.refinements,
            "check_s": round(sum(it.seconds for it in out.iterations), 3),
            "wall_s": round(time.perf_counter() - t0, 3),
            "peak_mb": round(_hwm_mb(), 1),
            "reason": out.reason or ""}


def run_row(args: argparse.Namespace, base: int, max_res: int) -> dict:
    cmd = [sys.executable, __file__, "--row", "--backend", args.backend, "--scenario", args.scenario,
           "--refine", args.refine, "--base", str(base), "--max", str(max_res), "--timeout", str(args.timeout)]
    if args.encoding:
        cmd += ["--encoding", args.encoding]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout + 120, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return {"base": base, "max": max_res, "verdict": "timeout", "reason": "bench process timed out"}
    if p.returncode != 0:
        return {"base": base, "max": max_res, "verdict": "error", "reason": p.stderr.strip().splitlines()[-1:]}
    return json.loads(p.stdout.strip().splitlines()[-1])


def grid_bench() -> dict:
    """Write a 512^3 binvox of the cell, then read it and build the pyramid in a fresh process."""
    code = r"""
import sys, time
from voxcegar.core.binvox import read_binvox
from voxcegar.core.abstraction import Abstraction
def hwm():  # VmHWM belongs to this exec'd image (ru_maxrss would carry the forking parent's peak)
    return int(next(l for l in open("/proc/self/status") if l.startswith("VmHWM")).split()[1]) / 1024
r0 = hwm()
t = time.perf_counter(); g, _ = read_binvox(sys.argv[1]); t_read = time.perf_counter() - t
a = Abstraction(g, 4); t_all = time.perf_counter() - t
print(t_read, t_all, hwm() - r0)
"""
    from voxcegar.core.binvox import write_binvox
    from voxcegar.core.grid import rasterize_boxes
    sys.path.insert(0, str(ROOT / "examples" / "pick_and_place"))
    from make_cell import cell
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "cell512.binvox"
        write_binvox(rasterize_boxes(cell(0.79), (0, 0, 0), 1.6, 512), path)
        p = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=600)
        t_read, t_all, peak = map(float, p.stdout.split())
    dense_mb = 512 ** 3 / 2 ** 20
    return {"read_s": round(t_read, 3), "read_and_pyramid_s": round(t_all, 3),
            "peak_above_imports_mb": round(peak, 1), "dense_mb": dense_mb, "ratio": round(peak / dense_mb, 2)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--backend", default="explicit")
    ap.add_argument("--scenario", default=str(ROOT / "examples" / "pick_and_place" / "collision.toml"))
    ap.add_argument("--encoding")
    ap.add_argument("--refine", default="single")
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--maxes", default="2,4,8,16,32,64,128")
    ap.add_argument("--bases", default="2,4,8,16,32,64")
    ap.add_argument("--no-grid", action="store_true", help="skip the 512^3 grid benchmark")
    ap.add_argument("--row", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--base", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--max", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.row:
        print(json.dumps(row(args)))
        return
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    cols = ["base", "max", "verdict", "length", "pose", "checks", "refinements", "check_s", "wall_s", "peak_mb",
            "reason"]
    t1 = [run_row(args, m, m) for m in map(int, args.maxes.split(","))]
    print(table(t1, f"Table I: direct runs, {args.backend}, {Path(args.scenario).name}", cols))
    t2 = [run_row(args, b, 128) for b in map(int, args.bases.split(","))]
    print(table(t2, f"Table II: workflow at Max 128, {args.backend}, refine {args.refine}", cols))
    RESULTS.mkdir(parents=True, exist_ok=True)
    stem = f"workflow_{args.backend}_{Path(args.scenario).stem}_{args.refine}"
    with open(RESULTS / f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["table"] + cols + ["backend", "encoding", "refine"], extrasaction="ignore")
        w.writeheader()
        for name, rows in (("I", t1), ("II", t2)):
            for r in rows:
                w.writerow({"table": name, **r})
    print(f"wrote {RESULTS / (stem + '.csv')}")
    if not args.no_grid:
        g = grid_bench()
        print(table([g], "512^3 binvox: read, then read + OR-pyramid (Base 4)", list(g)))


if __name__ == "__main__":
    main()
