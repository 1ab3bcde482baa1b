"""Issue 10's arm bench: the UR5 of examples/ur5_cell with about 40 spheres on a ~2,000-pose cycle at Max 256.

    python bench/bench_arm.py [--scenarios safe,collision] [--backends explicit,nusmv,bmc] [--max 256]
                              [--cover-radius 0.065] [--step 0.0038] [--refine all-at-pose] [--timeout 600]

The example's scenarios (the paper's pick-and-place cycle in joint space, cell.binvox at 256^3) with two
changes, written to --cache: `cover_radius` 0.065 m instead of the default 0.08 (41 cover spheres on the
URDF's own shapes instead of 26; a cuRobo YAML would replace the exact shapes by its spheres, so the cover
is kept) and `motion.step` 0.0038 m instead of 0.01 (the cycle is sampled at about 2,000 poses: 2,071 safe,
1,925 collision). Each run is `voxcegar verify` in its own process, base 4, end to end (peak RSS from
/usr/bin/time); `agree` compares a backend with the explicit run of the same scenario. Writes
bench/results/arm.csv.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from _common import table  # bench/ is on sys.path when run as a script
from _cli_run import code_version, csv_rows, dump, path_line, per_backend, rewrite_scenario, summary, verify

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "ur5_cell"
RESULTS = ROOT / "bench" / "results"

COLS = ["scenario", "backend", "encoding", "max", "spheres", "poses", "verdict", "length", "contact_pose", "link", "checks",
        "refinements", "cover_ref", "motion_ref", "loop_s", "total_s", "wall_s", "peak_mb", "load", "agree", "note"]


def scenario_file(name: str, cover_radius: float, step: float, cache: Path) -> Path:
    """The example's ``name``.toml with absolute paths, the finer cover and the finer step, in ``cache``."""
    return rewrite_scenario(
        EXAMPLE / f"{name}.toml", cache / f"ur5_{name}_r{cover_radius:g}_s{step:g}.toml",
        {"binvox": path_line("binvox", EXAMPLE),
         "urdf": lambda v: path_line("urdf", EXAMPLE)(v) + f"\ncover_radius = {cover_radius}",
         "step": lambda _: f"step = {step}"})


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", default="safe,collision", help="of examples/ur5_cell (near_miss: many minutes)")
    ap.add_argument("--backends", default="explicit,nusmv,bmc")
    ap.add_argument("--max", type=int, default=256)
    ap.add_argument("--cover-radius", type=float, default=0.065)
    ap.add_argument("--step", type=float, default=0.0038)
    ap.add_argument("--refine", default="all-at-pose", help="the example's strategy")
    ap.add_argument("--timeout", type=float, default=600.0, help="per run, seconds")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "voxcegar" / "bench")
    ap.add_argument("--out", type=Path, default=RESULTS / "arm.csv")
    args = ap.parse_args()
    head = code_version(ROOT)
    with csv_rows(args.out, COLS + ["cover_radius", "step", "refine", "commit"], COLS, ROOT, args.timeout) as (rows, keep):
        for scen in args.scenarios.split(","):
            toml = scenario_file(scen, args.cover_radius, args.step, args.cache)

            def run_one(backend: str, scen: str = scen, toml: Path = toml) -> tuple[dict, dict | None]:
                commit, load = code_version(ROOT), round(os.getloadavg()[0], 1)  # load: other users of the cores
                r = verify(toml, backend=backend, base=4, max_res=args.max, timeout=args.timeout, refine=args.refine)
                rep = r["report"]
                dump(rep, args.cache / "reports" / f"ur5_{scen}_{args.max}_{backend}.json")
                contact = ((rep or {}).get("counterexample") or {}).get("contact") or {}
                return ({"scenario": scen, "backend": backend, "max": args.max, "verdict": r["verdict"],
                         "wall_s": r["wall_s"], "peak_mb": r["peak_mb"], "note": r["note"],
                         "spheres": (rep or {}).get("spheres", ""), "link": contact.get("link", ""),
                         "cover_ref": sum(len([m for m in it.get("motion", []) if m.get("kind") == "cover"])
                                          for it in (rep or {}).get("iterations", [])) if rep else "",
                         "cover_radius": args.cover_radius, "step": args.step, "refine": args.refine,
                         "commit": commit, "load": load, **summary(rep)}, rep)

            per_backend(args.backends.split(","), run_one, keep)
    print(f"\nCSV: {args.out}")
    print(table(rows, f"UR5, cover_radius {args.cover_radius:g} m, step {args.step:g} m, Max {args.max}, base 4, "
                f"refine {args.refine}, end to end through the CLI ({head})", COLS))


if __name__ == "__main__":
    main()
