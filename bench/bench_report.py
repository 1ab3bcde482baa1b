"""The HTML report of the paper's collision example at Max 128: its size and how long headless Chromium takes
to open it (navigation to the first drawn frame of the 3D scene, read from the page), several times.

    python bench/bench_report.py [--runs 5] [--max 128] [--base 4]

Prints a table and writes bench/results/bench_report.csv. Done when: under 10 MB and under 3 s (median).
Needs Debian's chromium (plotly.js is vendored in core/assets).
"""

from __future__ import annotations

import argparse
import csv
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "tests"))  # the DevTools client the tests use

from _common import table  # noqa: E402
from browser import Browser, chromium  # noqa: E402

SIZE_LIMIT_MB, OPEN_LIMIT_S = 10.0, 3.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--max", type=int, default=128)
    ap.add_argument("--base", type=int, default=4)
    ap.add_argument("--output", default=str(HERE / "results" / "bench_report.csv"))
    args = ap.parse_args()
    if chromium() is None:
        print("bench_report: chromium not found (apt-get install chromium)", file=sys.stderr)
        return 4
    exe = Path(sys.executable).parent / "voxcegar"
    with tempfile.TemporaryDirectory() as d:
        html = Path(d) / "report.html"
        t = time.perf_counter()
        p = subprocess.run([str(exe), "verify", str(ROOT / "examples/pick_and_place/collision.toml"), "--backend",
                            "explicit", "--base", str(args.base), "--max", str(args.max), "--quiet",
                            "--report", str(html)], capture_output=True, text=True, timeout=600,
                           stdin=subprocess.DEVNULL)
        verify_s = time.perf_counter() - t
        if p.returncode != 1 or not html.exists():
            print(f"bench_report: verify failed (exit {p.returncode}): {p.stderr.strip()}", file=sys.stderr)
            return 6
        size_mb = html.stat().st_size / 2**20
        rows = []
        for run in range(1, args.runs + 1):
            with Browser(timeout=120) as b:  # a fresh browser each time: a cold open, as a reader's
                page = b.open(html, 1280, 900, wait=60)
                d_ = page.eval("JSON.stringify(document.body.dataset)")
                import json
                data = json.loads(d_)
                rows.append({"run": run, "state": page.state, "open_s": round(int(data.get("loadMs", -1)) / 1000, 3),
                             "draw_s": round(int(data.get("renderMs", -1)) / 1000, 3),
                             "wall_s": round(page.seconds, 3), "requests": len(page.requests()) - 1,
                             "resources": data.get("resources"), "size_mb": round(size_mb, 2),
                             "verify_s": round(verify_s, 2), "max": args.max, "base": args.base})
    cols = ["run", "state", "size_mb", "open_s", "draw_s", "wall_s", "requests", "resources", "verify_s"]
    print(table(rows, f"HTML report of collision.toml, Base {args.base} / Max {args.max} (open_s: navigation to "
                      f"the first drawn frame; wall_s: the same seen from outside the page)", cols))
    med = statistics.median(r["open_s"] for r in rows)
    ok = size_mb < SIZE_LIMIT_MB and med < OPEN_LIMIT_S and all(r["state"] == "1" and r["requests"] == 0
                                                                   for r in rows)
    print(f"size {size_mb:.2f} MB (limit {SIZE_LIMIT_MB:g}), median open {med:.2f} s (limit {OPEN_LIMIT_S:g}), "
          f"network requests {sum(r['requests'] for r in rows)}: {'ok' if ok else 'OVER'}")
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
