"""Benchmark: read a synthetic 512^3 binvox (a few boxes); time and peak memory.

Run: .venv/bin/python bench/bench_binvox.py [--res 512] [--repeats 5]
Prints a table and writes bench/results/binvox.csv.
Targets: read well under 3 s; peak traced memory <= 2x the dense grid (1 B/voxel).
"""

from __future__ import annotations

import argparse
import csv
import os
import pathlib
import statistics
import tempfile
import time
import tracemalloc

import numpy as np

from voxcegar.core.binvox import read_binvox, write_binvox
from voxcegar.core.grid import rasterize_boxes

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "binvox.csv"

BOXES = [  # (min, max) corners, metres, in a 1 m cube at the origin: a table and clutter
    ((0.05, 0.05, 0.00), (0.95, 0.95, 0.04)),
    ((0.10, 0.10, 0.04), (0.15, 0.15, 0.70)),
    ((0.30, 0.55, 0.04), (0.62, 0.80, 0.33)),
    ((0.70, 0.20, 0.04), (0.90, 0.45, 0.91)),
    ((0.42, 0.12, 0.50), (0.58, 0.30, 0.62)),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    res = args.res
    dense = res ** 3  # bytes: bool occupancy

    grid = rasterize_boxes(BOXES, (0.0, 0.0, 0.0), 1.0, res)
    solid = grid.solid
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f"boxes{res}.binvox")
        t0 = time.perf_counter()
        write_binvox(grid, path)
        write_s = time.perf_counter() - t0
        file_bytes = os.path.getsize(path)
        with open(path, "rb") as f:
            runs = len(f.read().split(b"\ndata\n", 1)[1]) // 2
        del grid

        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            g, _ = read_binvox(path)
            times.append(time.perf_counter() - t0)
            assert g.solid == solid, "read back a different grid"
            del g

        # Peak measured in its own run: tracemalloc sees numpy's buffers.
        tracemalloc.start()
        g, _ = read_binvox(path)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        del g

    row = {
        "resolution": res,
        "solid_voxels": solid,
        "file_bytes": file_bytes,
        "runs": runs,
        "write_s": round(write_s, 4),
        "read_s_best": round(min(times), 4),
        "read_s_median": round(statistics.median(times), 4),
        "peak_bytes": peak,
        "dense_bytes": dense,
        "peak_over_dense": round(peak / dense, 3),
        "numpy": np.__version__,
    }
    width = max(map(len, row))
    for k, v in row.items():
        print(f"{k:<{width}}  {v}")
    ok_t, ok_m = row["read_s_median"] < 3.0, row["peak_over_dense"] <= 2.0
    print(f"target read < 3 s: {'ok' if ok_t else 'MISSED'}; peak <= 2x dense: {'ok' if ok_m else 'MISSED'}")

    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    with open(RESULTS, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        w.writeheader()
        w.writerow(row)
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
