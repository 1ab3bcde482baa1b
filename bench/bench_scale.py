"""Issue 9's scale targets: the paper's cell at Max 128, 512 and 1024, direct against workflow, end to end.

    python bench/bench_scale.py [--sizes 128,512,1024] [--backends explicit,nusmv,bmc] [--solver-sizes 128,512]
                                [--scenarios collision,near_miss] [--timeout 600] [--no-fcl] [--fcl-margins 0,0.1]
                                [--cache DIR] [--out CSV] [--append]

The cells are rebuilt from examples/pick_and_place/make_cell.py's boxes at each size as binvox files in
--cache (default ~/.cache/voxcegar/bench/; nothing large goes into the repository), with the example's
scenarios pointed at them. Every run is `voxcegar verify` in its own process (peak RSS from /usr/bin/time):
explicit direct (--base = --max) and workflow (--base 4) at every size, the other backends' workflow at
--solver-sizes. `agree` compares each workflow run with the direct explicit run at that size (verdict, the
counterexample's poses, contact and voxel). The peer row: python-fcl checking the same sampled poses against
the SOLID voxels within reach of them (z-runs of voxels as boxes in a DynamicAABBTree), and within reach plus
0.1 m (a scene as the HTML report draws it), build and check timed apart; `ratio` is voxcegar's explicit
workflow wall time over FCL's build + check, `proof_ratio` its refinement loop (the proof: abstraction, checks,
refinements, contact; without Python's start, imports and reading the grid) over FCL's build + check. Writes
bench/results/scale.csv (the FCL rows too, mode "fcl").
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from _common import line, table  # bench/ is on sys.path when run as a script
from _cli_run import agree, code_version, dump, rewrite_scenario, summary, verify

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "pick_and_place"
RESULTS = ROOT / "bench" / "results"
#: scenario -> mounting plate top (make_cell.main's two cells)
PLATES = {"collision": 0.790, "near_miss": 0.8265}

COLS = ["scenario", "max", "mode", "backend", "encoding", "base", "verdict", "length", "contact_pose", "checks",
        "refinements", "poses", "loop_s", "total_s", "wall_s", "peak_mb", "load", "agree", "note"]
FCL_COLS = ["scenario", "max", "fcl_margin", "poses", "near_voxels", "boxes", "load_s", "build_s", "check_s", "hit_poses",
            "first_hit", "peak_mb", "voxcegar_s", "ratio", "proof_s", "proof_ratio"]


def make_cell(scenario: str, n: int, cache: Path) -> Path:
    """The example's cell for ``scenario`` at n^3 as a binvox in ``cache`` and a scenario file using it."""
    sys.path.insert(0, str(EXAMPLE))
    from make_cell import ORIGIN, SIDE, cell

    from voxcegar.core.binvox import write_binvox
    from voxcegar.core.grid import rasterize_boxes

    cache.mkdir(parents=True, exist_ok=True)
    vox = cache / f"cell_{scenario}_{n}.binvox"
    if not vox.exists():
        grid = rasterize_boxes(cell(PLATES[scenario]), ORIGIN, SIDE, n)
        tmp = vox.with_suffix(".tmp")
        write_binvox(grid, tmp)
        tmp.rename(vox)
        del grid
    return rewrite_scenario(EXAMPLE / f"{scenario}.toml", cache / f"{scenario}_{n}.toml",
                            {"binvox": lambda _: f'binvox = "{vox}"'})


def fcl_row(scenario: Path, margin: float) -> dict:
    """python-fcl on the scenario's sampled poses against the SOLID voxels within a sphere's reach plus
    ``margin`` metres of some pose (in this process; run by --fcl-row in a fresh one)."""
    import fcl

    from voxcegar.core.environment import load_grid
    from voxcegar.core.loop import body_of, body_sampling
    from voxcegar.core.motion import build_pose_graph
    from voxcegar.core.scenario import load_scenario

    s = load_scenario(scenario)
    body = body_of(s)
    graph = build_pose_graph([(x.name, x.waypoints) for x in s.segments], s.start, s.next, s.step,
                             **body_sampling(body, s.step))
    centres = body.centres(graph.configs)                          # (S, P, 3)
    reach = body.radii + float(getattr(s, "clearance", 0.0))      # (S,)
    near = reach + margin
    t0 = time.perf_counter()
    grid, _ = load_grid(s.environment, source=str(scenario))
    occ, t, vs = grid.occupancy, np.asarray(grid.translate, float), float(grid.voxel_size)
    t1 = time.perf_counter()
    # build: the SOLID voxels whose cube meets some pose's sphere's bounding cube, as z-runs, into the tree
    n = occ.shape[0]
    lo = np.clip(np.floor((centres - near[:, None, None] - t) / vs).astype(int), 0, n - 1).reshape(-1, 3)
    hi = np.clip(np.floor((centres + near[:, None, None] - t) / vs).astype(int), 0, n - 1).reshape(-1, 3)
    b0, b1 = lo.min(axis=0), hi.max(axis=0) + 1
    mask = np.zeros(tuple(b1 - b0), dtype=bool)
    for a, b in zip(lo - b0, hi - b0 + 1, strict=True):
        mask[a[0]:b[0], a[1]:b[1], a[2]:b[2]] = True
    mask &= occ[b0[0]:b1[0], b0[1]:b1[1], b0[2]:b1[2]]
    idx = np.argwhere(mask) + b0                                    # C order: z runs are consecutive rows
    new = np.ones(len(idx), dtype=bool)
    new[1:] = (idx[1:, 0] != idx[:-1, 0]) | (idx[1:, 1] != idx[:-1, 1]) | (idx[1:, 2] != idx[:-1, 2] + 1)
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], len(idx))[:len(starts)].astype(int) - 1   # empty when no voxel is near
    zlo, zhi = idx[starts, 2], idx[ends, 2] + 1
    objs = []
    for (x, y), z0, z1 in zip(idx[starts, :2], zlo, zhi, strict=True):
        c = t + vs * np.array([x + 0.5, y + 0.5, 0.5 * (z0 + z1)])
        objs.append(fcl.CollisionObject(fcl.Box(vs, vs, vs * (z1 - z0)), fcl.Transform(c)))
    manager = fcl.DynamicAABBTreeCollisionManager()
    manager.registerObjects(objs)
    manager.setup()
    t2 = time.perf_counter()
    spheres = [fcl.CollisionObject(fcl.Sphere(float(r)), fcl.Transform()) for r in reach]
    hits = np.zeros(graph.n_poses, dtype=bool)
    for p in range(graph.n_poses):
        for k, obj in enumerate(spheres):
            obj.setTranslation(centres[k, p])
            data = fcl.CollisionData(request=fcl.CollisionRequest())
            manager.collide(obj, data, fcl.defaultCollisionCallback)
            if data.result.is_collision:
                hits[p] = True
                break
    t3 = time.perf_counter()
    with open("/proc/self/status") as f:
        peak = int(next(ln for ln in f if ln.startswith("VmHWM")).split()[1]) / 1024
    first = int(np.argmax(hits)) if hits.any() else ""
    return {"poses": graph.n_poses, "near_voxels": len(idx), "boxes": len(objs), "load_s": round(t1 - t0, 3),
            "build_s": round(t2 - t1, 3), "check_s": round(t3 - t2, 3), "hit_poses": int(hits.sum()),
            "first_hit": first, "peak_mb": round(peak, 1)}


def run_fcl(scenario: Path, margin: float, timeout: float) -> dict:
    try:
        p = subprocess.run([sys.executable, __file__, "--fcl-row", str(scenario), "--fcl-margin", str(margin)],
                           capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return {"note": "timeout"}
    if p.returncode != 0:
        return {"note": "error: " + " ".join(p.stderr.strip().splitlines()[-1:])}
    return json.loads(p.stdout.strip().splitlines()[-1])


def plan(sizes: list[int], backends: list[str], solver_sizes: list[int]) -> list[tuple[int, str, str, int]]:
    """(max, mode, backend, base) in running order: per size, direct explicit first (the reference)."""
    out = []
    for n in sizes:
        out.append((n, "direct", "explicit", n))
        out.append((n, "workflow", "explicit", 4))
        out += [(n, "workflow", b, 4) for b in backends if b != "explicit" and n in solver_sizes]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="128,512,1024")
    ap.add_argument("--backends", default="explicit,nusmv,bmc")
    ap.add_argument("--solver-sizes", default="128,512", help="sizes at which backends other than explicit run")
    ap.add_argument("--scenarios", default="collision,near_miss")
    ap.add_argument("--timeout", type=float, default=600.0, help="per run, seconds")
    ap.add_argument("--no-fcl", action="store_true")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "voxcegar" / "bench")
    ap.add_argument("--out", type=Path, default=RESULTS / "scale.csv")
    ap.add_argument("--append", action="store_true", help="add rows to --out (run the sizes in several goes)")
    ap.add_argument("--fcl-margins", default="0,0.1",
                    help="metres beyond a sphere's reach from which FCL gets the SOLID voxels (one row each)")
    ap.add_argument("--fcl-row", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--fcl-margin", type=float, default=0.0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.fcl_row:
        print(json.dumps(fcl_row(args.fcl_row, args.fcl_margin)))
        return
    sizes = [int(v) for v in args.sizes.split(",")]
    backends = args.backends.split(",")
    solver_sizes = [int(v) for v in args.solver_sizes.split(",")]
    head = code_version(ROOT)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"voxcegar at {head}; timeout {args.timeout:g} s per run", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    rows, fcl_rows = [], []
    fields = COLS + [c for c in FCL_COLS if c not in COLS] + ["commit"]
    fresh = not (args.append and args.out.exists())
    with open(args.out, "w" if fresh else "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        if fresh:
            w.writeheader()
        for scen in args.scenarios.split(","):
            reference: dict[int, dict | None] = {}
            for n, mode, backend, base in plan(sizes, backends, solver_sizes):
                toml = make_cell(scen, n, args.cache)
                commit, load = code_version(ROOT), round(os.getloadavg()[0], 1)  # load: other users of the cores
                r = verify(toml, backend=backend, base=base, max_res=n, timeout=args.timeout)
                dump(r["report"], args.cache / "reports" / f"{scen}_{n}_{mode}_{backend}.json")
                row = {"scenario": scen, "max": n, "mode": mode, "backend": backend, "base": base,
                       "verdict": r["verdict"], "wall_s": r["wall_s"], "peak_mb": r["peak_mb"], "note": r["note"],
                       "commit": commit, "load": load, **summary(r["report"])}
                if mode == "direct":
                    reference[n] = r["report"]
                else:
                    row["agree"] = agree(r["report"], reference.get(n))
                rows.append(row)
                w.writerow(row)
                fh.flush()
                print(line(row, COLS, COLS), flush=True)
            if not args.no_fcl:
                for n, margin in ((n, float(m)) for n in sizes for m in args.fcl_margins.split(",")):
                    f = {"scenario": scen, "max": n, "mode": "fcl", "backend": "python-fcl", "commit": head,
                         "fcl_margin": margin, **run_fcl(make_cell(scen, n, args.cache), margin, args.timeout)}
                    wf = next((r for r in rows if r["scenario"] == scen and r["max"] == n
                               and r["mode"] == "workflow" and r["backend"] == "explicit"), None)
                    if wf and wf["verdict"] in ("safe", "unsafe") and "build_s" in f:
                        f["voxcegar_s"] = wf["wall_s"]
                        f["ratio"] = round(float(wf["wall_s"]) / (f["build_s"] + f["check_s"]), 1)
                        # the proof alone: the refinement loop (abstraction, checks, refinements, contact), without
                        # Python's start, the plugins' imports and reading the grid, which FCL's build does not time
                        f["proof_s"] = wf.get("loop_s", "")
                        if f["proof_s"] != "":
                            f["proof_ratio"] = round(float(f["proof_s"]) / (f["build_s"] + f["check_s"]), 1)
                    fcl_rows.append(f)
                    w.writerow(f)
                    fh.flush()
                    print("fcl  " + line(f, FCL_COLS + ["note"], FCL_COLS + ["note"]), flush=True)
    print(f"\nCSV: {args.out}")
    print(table(rows, f"Scale: the paper's cell at Max {args.sizes}, end to end through the CLI ({head})",
                COLS))
    if fcl_rows:
        print(table(fcl_rows, "python-fcl peer: the same sampled poses, SOLID voxels within reach (no proof, "
                    "unsound between poses); ratio = voxcegar workflow wall / (build + check); proof_ratio = the "
                    "workflow's loop / (build + check)", FCL_COLS))


if __name__ == "__main__":
    main()
