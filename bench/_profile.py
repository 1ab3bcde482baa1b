"""Profile one `voxcegar verify` run under cProfile and print its top functions (by cumulative and by own time).

    python bench/_profile.py SCENARIO --backend explicit --base 4 --max 512 [--refine single] [--timeout 600]
                             [--top 15] [--prof /tmp/run.prof]

The run goes through the CLI in its own process like the benches' rows (bench/_cli_run.py), so the numbers
include loading and preparing; cProfile slows pure-Python code more than numpy, so use the times as shares.
"""

from __future__ import annotations

import argparse
import io
import pstats
import sys
from pathlib import Path

from _cli_run import summary, verify  # bench/ is on sys.path when run as a script


#: the CLI under cProfile; SIGTERM (the bench's kill past the time limit) still writes the profile
RUN = """import cProfile, signal, sys
from voxcegar.core.cli import main
signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
prof = cProfile.Profile()
try:
    code = prof.runcall(main, sys.argv[2:])
finally:
    prof.dump_stats(sys.argv[1])
sys.exit(code)
"""


def top(prof: Path, key: str, n: int) -> str:
    out = io.StringIO()
    pstats.Stats(str(prof), stream=out).strip_dirs().sort_stats(key).print_stats(n)
    text = out.getvalue()
    return text[text.index("   ncalls"):].rstrip() if "   ncalls" in text else text


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", type=Path)
    ap.add_argument("--backend", default="explicit")
    ap.add_argument("--base", type=int, default=4)
    ap.add_argument("--max", type=int, required=True)
    ap.add_argument("--refine", default="single")
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--prof", type=Path, default=Path("/tmp/voxcegar-bench.prof"))
    args = ap.parse_args()
    prefix = [sys.executable, "-c", RUN, str(args.prof)]
    args.prof.unlink(missing_ok=True)  # a stale profile must not pass for this run's own
    r = verify(args.scenario, backend=args.backend, base=args.base, max_res=args.max, timeout=args.timeout,
               refine=args.refine, prefix=prefix)
    print(f"{args.scenario.name} {args.backend} base {args.base} max {args.max}: {r['verdict']}, "
          f"wall {r['wall_s']} s (under cProfile), peak {r['peak_mb']} MB, {summary(r['report'])} {r['note']}")
    if not args.prof.exists():
        print("no profile written (the run was killed)")
        return
    for key, what in (("cumulative", "cumulative"), ("tottime", "own time")):
        print(f"\ntop {args.top} by {what}:\n{top(args.prof, key, args.top)}")


if __name__ == "__main__":
    main()
