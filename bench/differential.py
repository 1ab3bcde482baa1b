"""Random differential campaign: every verdict against the exact oracle (tests/oracle.py).

    python bench/differential.py [--scenes 500] [--seed 1] [--subset-every 7] [--timeout 20]
                                 [--max-res 4,8,16,32] [--csv bench/results/differential.csv] [--keep DIR]
                                 [--option BACKEND:KEY=VALUE ...]

Every scene runs on explicit/single at --base 2 --max M (the workflow) and --base M --max M (direct); every
``subset-every``-th scene also on bmc and nusmv with all-at-pose and deep (those available).  Prints the
table (scenes, runs, unsound, UNSAFE without contact / with an unreal contact report, UNKNOWN with reasons,
disagreements) and the failing runs, and writes one CSV row per run.  Exit 1 when anything is unsound,
UNSAFE without contact, an unreal contact report or a disagreement.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

import oracle as O  # noqa: E402
from _common import write_csv  # noqa: E402  (bench/ is on sys.path when run as a script)

COLS = ["scene", "kind_env", "tags", "max", "base", "backend", "refine", "mode", "code", "verdict", "kind",
        "margin", "contact", "exact", "target", "clearance", "clearance_echo", "seconds", "reason", "problems",
        "fields", "path"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=500)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--subset-every", type=int, default=7)
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--max-res", default="4,8,16,32")
    ap.add_argument("--csv", default=str(HERE / "results" / "differential.csv"))
    ap.add_argument("--keep", default=None, help="write the scenes here (default: a temporary folder)")
    ap.add_argument("--option", action="append", default=[], metavar="BACKEND:KEY=VALUE",
                    help="a backend option for that backend's runs, repeatable (nusmv:word_min=2)")
    a = ap.parse_args(argv)
    max_res = tuple(int(x) for x in a.max_res.split(","))
    folder = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="vxdiff_"))
    t0 = time.perf_counter()

    def progress(i, r):
        if r["kind"] != "ok":
            print(f"[{i}] {r['backend']}/{r['refine']} base {r['base']} max {r['max']}: {r['kind']} "
                  f"(margin {r['margin']:.3g} m; {r['tags']}): {'; '.join(r['problems'][:2])}", flush=True)

    options: dict[str, tuple[str, ...]] = {}
    for o in a.option:
        backend, _, kv = o.partition(":")
        options[backend] = (*options.get(backend, ()), "-o", kv)
    rows, _ = O.campaign(a.scenes, a.seed, folder, subset_every=a.subset_every, max_res=max_res,
                         timeout=a.timeout, progress=progress, options=options)
    s = O.summary(rows)
    print()
    print(f"differential campaign: seed {a.seed}, Max in {max_res}, timeout {a.timeout} s, "
          f"{time.perf_counter() - t0:.0f} s, scenes in {folder}")
    for k, v in s.items():
        if k != "unknown reasons":
            print(f"  {k:58s} {v}")
    reasons = Counter(O._reason_class(r["reason"]) for r in rows if r["kind"] in ("unknown", "unknown_far"))
    for k, v in reasons.most_common():
        print(f"  UNKNOWN x{v}: {k}")
    by_backend = Counter((r["backend"], r["refine"], r["kind"]) for r in rows)
    print("  per backend/strategy: " + ", ".join(f"{b}/{r} {k}={n}" for (b, r, k), n in sorted(by_backend.items())))
    out = write_csv(Path(a.csv), ({**r, "problems": " | ".join(r["problems"]),
                                   "fields": " | ".join(r.get("fields", []))} for r in rows), COLS)
    print(f"wrote {out}")
    bad = (s["unsound (SAFE with contact)"] + s["UNSAFE without contact"] + s["UNSAFE with an unreal contact report"]
           + s["scenes where backends disagree (SAFE vs UNSAFE)"])
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
