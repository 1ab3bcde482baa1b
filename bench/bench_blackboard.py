"""Issue 12's blackboard as model variables, at growing numbers of entries: n sensor flags, one motion per flag.

    python bench/bench_blackboard.py [--flags 2,4,6,8,10,12] [--backends explicit,nusmv,bmc] [--max 32]
                                     [--timeout 300] [--cache DIR]

The tree: for each i a Fallback reads a sensor (an "any" outcome) and stores it, ``f_i := true`` or
``f_i := false``, then moves to a waypoint (so the robot has moved since each flag was set); at the end an
IfThenElse on ``f_1 && ... && f_n`` moves into a block (all sensors succeeded: UNSAFE, the run of length about
n motions) or away. The explicit product (`compile_behaviour(symbolic=False)`, the values in the tree states)
samples every motion after flag i once per valuation of f_1..f_i: about 2^n copies of the last motions' poses,
each with its own geometry; with the entries as model variables the poses are sampled once and the checker
explores the 2^n valuations. Prints, per n: tree states (each a pose with its geometry) and compile seconds both
ways, and the
CLI run (one process per backend, end to end: verdict, length, checks, seconds). Writes
bench/results/blackboard.csv. Not a timed test.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

from _common import table  # bench/ is on sys.path when run as a script
from _cli_run import code_version, csv_rows, per_backend, summary, verify

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
COLS = ["flags", "mode", "tree_states", "compile_s", "backend", "verdict", "length", "checks",
        "loop_s", "wall_s", "agree", "load", "note"]

TOML = """\
name = "{n} sensor flags on the blackboard"
[environment]
boxes = [{{min = [0.2, 0.2, 0.2], max = [0.4, 0.4, 0.4], name = "block"}}]
bounds = {{min = [0.0, 0.0, 0.0], size = 1.6}}
resolution = 32
[robot]
radius = 0.04
[motion]
step = 0.05
[behaviour]
tree = "task.xml"
start = "w0"
[behaviour.motions]
MoveL = {{ port = "target", path = "linear" }}
[behaviour.outcomes]
Sensor = "any"
[targets]
block = [0.3, 0.3, 0.3]
clear = [1.3, 1.3, 0.8]
{targets}
"""


def files(n: int, folder: Path) -> Path:
    """The scenario with ``n`` flags in ``folder``: s.toml and task.xml."""
    skills = []
    for i in range(1, n + 1):
        skills.append(f"""      <Fallback>
        <Sequence><Sensor name="sensor_{i}"/><Script code="f{i} := true"/></Sequence>
        <Script code="f{i} := false"/>
      </Fallback>
      <MoveL name="to_w{i}" target="w{i}"/>""")
    cond = " &amp;&amp; ".join(f"f{i}" for i in range(1, n + 1))
    xml = f"""<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
{chr(10).join(skills)}
      <IfThenElse>
        <ScriptCondition code="{cond}"/>
        <MoveL name="into_block" target="block"/>
        <MoveL name="away" target="clear"/>
      </IfThenElse>
    </Sequence>
  </BehaviorTree>
</root>
"""
    # waypoints on a circle round the cell's middle, 0.5 m across, away from the block
    import math
    targets = "\n".join(f"w{i} = [{0.9 + 0.25 * math.cos(i):.4f}, {0.9 + 0.25 * math.sin(i):.4f}, 0.9]"
                        for i in range(n + 1))
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "task.xml").write_text(xml)
    (folder / "s.toml").write_text(TOML.format(n=n, targets=targets))
    return folder / "s.toml"


def compiled(path: Path, symbolic: bool) -> dict:
    from voxcegar.core.behaviour.compile import compile_behaviour
    from voxcegar.core.behaviour.tree import BehaviourError
    from voxcegar.core.scenario import load_scenario
    spec = load_scenario(path).behaviour_spec
    t0 = time.perf_counter()
    try:
        cb = compile_behaviour(spec, symbolic=symbolic)
    except BehaviourError as e:
        return {"tree_states": "", "compile_s": round(time.perf_counter() - t0, 2),
                "note": str(e).split(": ", 1)[-1][:80]}
    return {"tree_states": cb.n_states, "compile_s": round(time.perf_counter() - t0, 2),
            "note": f"variables: {', '.join(n for n, _ in cb.entries.values()) or 'none'}"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flags", default="2,4,6,8,10,12")
    ap.add_argument("--backends", default="explicit,nusmv,bmc")
    ap.add_argument("--max", type=int, default=32)
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "voxcegar" / "bench" / "blackboard")
    ap.add_argument("--out", type=Path, default=RESULTS / "blackboard.csv")
    args = ap.parse_args()
    commit = code_version(ROOT)
    with csv_rows(args.out, [*COLS, "commit"], COLS, ROOT, args.timeout) as (rows, keep):
        for n in (int(x) for x in args.flags.split(",")):
            path = files(n, args.cache / f"flags{n}")
            keep({"flags": n, "mode": "product", **compiled(path, False), "commit": commit})
            sym = compiled(path, True)

            def run_one(backend: str, path: Path = path, n: int = n, sym: dict = sym) -> tuple[dict, dict | None]:
                r = verify(path, backend=backend, base=2, max_res=args.max, timeout=args.timeout)
                s = summary(r["report"])
                row = {"flags": n, "mode": "variables", **sym, "backend": backend, "verdict": r["verdict"],
                       "length": s.get("length", ""), "checks": s.get("checks", ""), "loop_s": s.get("loop_s", ""),
                       "wall_s": r["wall_s"], "load": round(os.getloadavg()[0], 1),
                       "note": (r["note"] or sym["note"])[:80], "commit": commit}
                return row, r["report"]

            per_backend(args.backends.split(","), run_one, keep)
    print(f"\nCSV: {args.out}  ({platform.node()}, {os.cpu_count()} cores)")
    print(table(rows, f"n sensor flags as model variables vs the explicit product, Max {args.max}", COLS[:-1]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
