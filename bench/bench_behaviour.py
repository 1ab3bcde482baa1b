"""Bench: a generated behaviour tree of issue 12's size (50 nodes, 20 motions) compiled and verified.

    python bench/bench_behaviour.py [--seeds 3] [--backends explicit,nusmv] [--max 128] [--base 4] [--timeout 300]
                                    [--minimize both|yes|no] [--blackboard]

Each seed's tree is a root Sequence of five skills built from templates (Fallbacks over "any" conditions,
a ReactiveSequence that can halt its motion, IfThenElse, RetryUntilSuccessful, Timeout), its 20 motions going to
targets drawn in the free box above the right tray of examples/pick_and_place (x 1.0-1.4, y 0.2-0.6,
z 1.0-1.4 m, the region safe.toml proves empty), so the expected verdict is SAFE ("safe"); the variant "near"
moves one target to 4.25 cm above the middle tray's rim (its top is at z = 0.80 m), so the 4 cm gripper passes
2.5 mm above it there (SAFE, after voxel refinement); "collide" moves it onto the tray's floor (0.80, 0.70, 0.78),
so that only the branches reaching it collide (UNSAFE). Each tree is compiled as it is and minimized (compile_behaviour(minimize=True), the bisimulation
quotient). ``--blackboard``: the first skill chooses a goal on the blackboard under a condition, moves to it and
decides on it after the motion (the goal is a model variable; ``variables``, ``enumerated`` columns). Prints a
table (states, compile seconds, verdict, check seconds) and writes bench/results/behaviour.csv (with
``--blackboard`` behaviour_blackboard.csv; the 1-minute load average per row: the cores are shared). Not a timed
test.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "examples" / "pick_and_place" / "safe.toml"
RESULTS = ROOT / "bench" / "results"
#: one target per variant: none, 2.5 mm above the middle tray's rim (for the 4 cm gripper), on its floor
MOVED = {"safe": None, "near": np.array([0.80, 0.70, 0.8425]), "collide": np.array([0.80, 0.70, 0.78])}


def generated_tree(seed: int, variant: str = "safe", blackboard: bool = False):
    """(root BtNode with 50 nodes of which 20 are MoveL, targets {name: (3,)}): the bench's tree; ``variant``
    (a key of :data:`MOVED`) moves target t7. ``blackboard``: the first skill is :func:`t4`'s, which chooses a
    goal on the blackboard and decides on it a motion later (52 nodes)."""
    from voxcegar.core.behaviour.tree import BtNode
    rng = np.random.default_rng(seed)
    targets = {"home": np.array([1.2, 0.4, 1.4])}
    for k in range(8):
        targets[f"t{k}"] = np.round(rng.uniform([1.0, 0.2, 1.0], [1.4, 0.6, 1.4]), 3)
    moved = MOVED[variant]
    if moved is not None:
        targets["t7"] = moved

    def N(kind, *children, **attrs):
        return BtNode(kind, kind, dict(attrs), list(children), "", "generated.xml", 1)

    def move():
        return N("MoveL", target=f"t{int(rng.integers(8))}")

    def cond():
        return N(str(rng.choice(["IsClear", "IsHumanNear", "HasPart"])))

    def t1():   # 10 nodes, 4 motions: a guarded approach, a retried grasp
        return N("Sequence", move(), N("Fallback", cond(), move()),
                 N("RetryUntilSuccessful", N("Sequence", move(), cond()), num_attempts="2"), move())

    def t2():   # 10 nodes, 4 motions: a motion a condition may halt, then its recovery from where it stopped
        return N("Sequence", N("Fallback", N("ReactiveSequence", cond(), move()), move()),
                 N("IfThenElse", cond(), move(), move()))

    def t3():   # 9 nodes, 4 motions
        return N("Sequence", move(), N("ForceSuccess", move()), N("Timeout", move(), msec="500"),
                 N("Fallback", cond(), move()))

    def t4():   # 12 nodes, 4 motions: a goal chosen by a condition, moved to, and decided on after the motion
        a, b = (f"t{int(k)}" for k in rng.choice(8, size=2, replace=False))
        return N("Sequence", N("Fallback", N("Sequence", cond(), N("Script", code=f"goal := '{a}'")),
                               N("Script", code=f"goal := '{b}'")),
                 N("MoveL", target="{goal}"), move(),
                 N("IfThenElse", N("ScriptCondition", code=f"goal == '{a}'"), move(), move()))

    skills = [t1() if rng.random() < 0.5 else t2() for _ in range(4)] + [t3()]
    if blackboard:
        skills[0] = t4()
    root = N("Sequence", *skills)

    def name(n, prefix, siblings):   # the front end's paths: a [i] suffix where siblings share a name
        same = [x for x in siblings if x.name == n.name]
        k = next(i for i, x in enumerate(same) if x is n)
        n.path = f"{prefix}/{n.name}" if len(same) == 1 else f"{prefix}/{n.name}[{k}]"
        for c in n.children:
            name(c, n.path, n.children)

    name(root, "MainTree", [root])
    return root, targets


def problem(graph, grid, radius: float):
    """The loop's Problem for a compiled graph over ``grid``: what core.loop.prepare builds for segments."""
    from voxcegar.core.body import SphereBody
    from voxcegar.core.geometry import Stencil
    from voxcegar.core.loop import Problem
    body = SphereBody([((0.0, 0.0, 0.0), radius)])
    infl = body.inflation(graph.configs, graph.edges(), graph.n_poses)
    st = Stencil.from_centres(body.centres(graph.configs), body.radii, infl, grid.translate, grid.voxel_size,
                              grid.resolution, 0.0)
    return Problem("bench behaviour", grid, graph, st, st.envelope(occupancy=grid.occupancy), body)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--backends", default="explicit,nusmv")
    ap.add_argument("--max", type=int, default=128)
    ap.add_argument("--base", type=int, default=4)
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--minimize", choices=["both", "yes", "no"], default="both")
    ap.add_argument("--blackboard", action="store_true",
                    help="trees whose first skill keeps a goal on the blackboard (a model variable)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "bench"))
    from _common import table
    from voxcegar.core import plugins
    from voxcegar.core.behaviour.compile import compile_behaviour
    from voxcegar.core.environment import load_grid, max_grid
    from voxcegar.core.loop import run
    from voxcegar.core.scenario import load_scenario
    from voxcegar.core.behaviour.spec import BehaviourSpec, MotionType

    scenario = load_scenario(CELL)
    grid, _ = load_grid(scenario.environment, source=str(CELL))
    grid, _ = max_grid(grid, args.max, str(CELL))
    rows = []
    minimize = {"both": (False, True), "yes": (True,), "no": (False,)}[args.minimize]
    runs = [(seed, v, m) for seed in range(args.seeds) for v in MOVED for m in minimize]
    for seed, variant, mini in runs:
        tree, targets = generated_tree(seed, variant, args.blackboard)
        n_nodes = sum(1 for _ in tree.walk())
        n_moves = sum(1 for n in tree.walk() if n.kind == "MoveL")
        spec = BehaviourSpec(tree, {"MoveL": MotionType("target", "linear")},
                             {"IsClear": "any", "IsHumanNear": "any", "HasPart": "any"}, targets, "home",
                             scenario.step)
        t0 = time.perf_counter()
        cb = compile_behaviour(spec, minimize=mini)
        compile_s = time.perf_counter() - t0
        distinct = len(np.unique(np.round(cb.graph.positions, 9), axis=0))
        # the explicit product (the values in the tree states) for comparison: as many states or more
        product = cb.n_states if not cb.entries else compile_behaviour(spec, minimize=mini, symbolic=False).n_states
        t1 = time.perf_counter()
        prob = problem(cb.graph, grid, scenario.radius)
        prepare_s = time.perf_counter() - t1
        for name in args.backends.split(","):
            cls = plugins.get_backend(name)
            ok, why = cls.availability()
            row = {"seed": seed, "variant": variant, "minimized": mini, "nodes": n_nodes,
                   "motions": n_moves, "states": cb.n_states, "positions": distinct,
                   "variables": ";".join(f"{n}:{len(v)}" for n, v in cb.entries.values()),
                   "product_states": product,
                   "enumerated": ";".join(cb.enumerated),
                   "edges": sum(len(s) for s in cb.graph.successors), "compile_s": round(compile_s, 2),
                   "prepare_s": round(prepare_s, 2), "backend": name, "max": args.max, "base": args.base}
            if not ok:
                rows.append({**row, "verdict": "unavailable", "note": why})
                continue
            t2 = time.perf_counter()
            out = run(prob, cls(), plugins.get_refiner("single")(),
                      plugins.get_encoding(cls.preferred_encoding)(), args.base, timeout=args.timeout)
            row.update({"verdict": out.verdict.name, "checks": len(out.iterations),
                        "check_s": round(sum(it.seconds for it in out.iterations), 2),
                        "loop_s": round(time.perf_counter() - t2, 2), "load": round(os.getloadavg()[0], 1),
                        "note": out.reason or ""})
            if out.counterexample is not None:
                ev = cb.behaviour_of([s["pose"] for s in out.counterexample.steps], out.counterexample.values)
                row["note"] = f"run of {out.counterexample.length} poses, {len(ev)} leaf events"
            rows.append(row)
            print(" ".join(f"{k}={v}" for k, v in row.items() if v != ""), flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    fields = ["seed", "variant", "minimized", "nodes", "motions", "states", "positions", "variables", "enumerated",
              "product_states",
              "edges", "compile_s", "prepare_s",
              "backend", "max", "base", "verdict", "checks", "check_s", "loop_s", "load", "note"]
    out_csv = RESULTS / ("behaviour_blackboard.csv" if args.blackboard else "behaviour.csv")
    with open(out_csv, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    print(f"\nCSV: {out_csv}")
    print(table(rows, f"behaviour trees of 50 nodes and 20 motions at Max {args.max}, Base {args.base}", fields[:-1]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
