"""Bench: the geb079 corridor end to end (read the .bt, build the 512^3 Max grid, verify) for unknown = free
and solid; prints a table and writes bench/results/sources.csv. Not a timed test. Needs ../shared/data."""

from __future__ import annotations

import csv
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GEB = ROOT.parent / "shared" / "data" / "octomap" / "geb079.bt"
sys.path.insert(0, str(ROOT / "tests"))


def main() -> int:
    from workflow import verify
    if not GEB.is_file():
        print(f"bench_sources: {GEB} not found (../shared is absent)")
        return 1
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for unknown in ("free", "solid"):
            f = Path(d) / f"{unknown}.toml"
            f.write_text(f'[environment]\noctomap = "{GEB}"\nunknown = "{unknown}"\n[robot]\nradius = 0.06\n'
                         '[motion]\nstep = 0.05\n[[motion.segment]]\nname = "corridor"\n'
                         'waypoints = [[-5.0, 0.2, 1.24], [25.0, 0.2, 1.24]]\n')
            t0 = time.perf_counter()
            out = verify(f, base=4, max_res=512)
            rows.append({"unknown": unknown, "max": 512, "verdict": out.verdict.name,
                         "iterations": len(out.iterations), "seconds": round(time.perf_counter() - t0, 2)})
    print(f"{'unknown':8s} {'max':>5s} {'verdict':8s} {'iterations':>10s} {'seconds':>8s}")
    for r in rows:
        print(f"{r['unknown']:8s} {r['max']:5d} {r['verdict']:8s} {r['iterations']:10d} {r['seconds']:8.2f}")
    out_csv = ROOT / "bench" / "results" / "sources.csv"
    out_csv.parent.mkdir(exist_ok=True)
    with open(out_csv, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out_csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
