"""Issue 9's long behaviours: the paper's cycle at a step fine enough for about 10^5 poses, Max 256, every backend.

    python bench/bench_long.py [--scenarios near_miss,collision] [--backends explicit,nusmv,bmc] [--max 256]
                               [--step 0.00004] [--timeout 600] [--cache DIR] [--out CSV]

The example's scenarios (examples/pick_and_place, cell.binvox / cell_near_miss.binvox at their own 128^3,
checked at --max) with `motion.step` set to --step, written to --cache. Each run is `voxcegar verify` in its
own process, base 4, end to end (peak RSS from /usr/bin/time); `agree` compares a backend with the explicit
run of the same scenario (verdict, poses, contact, voxel). Writes bench/results/long.csv.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from _common import table  # bench/ is on sys.path when run as a script
from _cli_run import code_version, csv_rows, dump, path_line, per_backend, rewrite_scenario, summary, verify

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "pick_and_place"
RESULTS = ROOT / "bench" / "results"

COLS = ["scenario", "backend", "max", "step", "poses", "verdict", "length", "contact_pose", "checks", "refinements",
        "motion_ref", "loop_s", "total_s", "wall_s", "peak_mb", "load", "agree", "note"]


def scenario_file(name: str, step: float, cache: Path) -> Path:
    """The example's ``name``.toml with an absolute grid path and ``step``, in ``cache``."""
    return rewrite_scenario(EXAMPLE / f"{name}.toml", cache / f"long_{name}_s{step:g}.toml",
                            {"binvox": path_line("binvox", EXAMPLE),
                             "step": lambda _: f"step = {step}"})


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", default="near_miss,collision", help="of examples/pick_and_place")
    ap.add_argument("--backends", default="explicit,nusmv,bmc")
    ap.add_argument("--max", type=int, default=256)
    ap.add_argument("--step", type=float, default=0.00004, help="metres (0.00004: about 10^5 poses)")
    ap.add_argument("--timeout", type=float, default=600.0, help="per run, seconds")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "voxcegar" / "bench")
    ap.add_argument("--out", type=Path, default=RESULTS / "long.csv")
    args = ap.parse_args()
    head = code_version(ROOT)
    with csv_rows(args.out, COLS + ["commit"], COLS, ROOT, args.timeout) as (rows, keep):
        for scen in args.scenarios.split(","):
            toml = scenario_file(scen, args.step, args.cache)

            def run_one(backend: str, scen: str = scen, toml: Path = toml) -> tuple[dict, dict | None]:
                commit, load = code_version(ROOT), round(os.getloadavg()[0], 1)  # load: other users of the cores
                r = verify(toml, backend=backend, base=4, max_res=args.max, timeout=args.timeout)
                rep = r["report"]
                dump(rep, args.cache / "reports" / f"long_{scen}_{args.max}_{backend}.json")
                return ({"scenario": scen, "backend": backend, "max": args.max, "step": args.step,
                         "verdict": r["verdict"], "wall_s": r["wall_s"], "peak_mb": r["peak_mb"], "note": r["note"],
                         "commit": commit, "load": load, **summary(rep)}, rep)

            per_backend(args.backends.split(","), run_one, keep)
    print(f"\nCSV: {args.out}")
    print(table(rows, f"the paper's cycle at step {args.step:g} m, Max {args.max}, base 4, end to end through "
                f"the CLI ({head})", COLS))


if __name__ == "__main__":
    main()
