"""Random differential campaign for behaviour trees: the blackboard as model variables against the explicit product.

    python bench/differential_bt.py [--scenes 120] [--seed 1] [--timeout 60] [--backends explicit,nusmv,bmc]
                                    [--kind mixed|random|heavy] [--csv bench/results/differential_bt.csv]
                                    [--keep DIR] [--jobs 1]

Every scene (a random tree in a small boxes cell: ``bt_random``'s trees, or this file's blackboard-heavy ones
with flags, small ints, strings, ``{goal}`` targets, Switch on entries, ``_while`` / ``_skipIf`` on entries,
SubTree ports) is verified on each backend with the symbolic compile (the default: the entries are model
variables) and with the explicit product (``compile_behaviour(spec, symbolic=False)``), each run in its own
process with a time limit. Checked per scene:

- verdicts: all SAFE / UNSAFE agree (UNKNOWN aside), and agree with an independent oracle: a search over the
  explicit product's ticks for a step whose swept sphere meets a SOLID Max voxel (exact segment-to-cube
  distance), which also gives the fewest ticks to a contact;
- lengths: the shortest backends (explicit, nusmv) give equal counterexample lengths across backends and modes
  (in ticks: poses of the compiled behaviour, refinement's poses not counted; and in poses within a mode), equal
  to the oracle's;
- every counterexample is a path of its model (``graph.moves`` with its ``values``, step by step) and, for the
  symbolic compile, an execution of the explicit product (same positions and tick events, simulated on its
  states); its contact is real (a SOLID voxel within the radius of the step's segment).

Prints the table and the failing scenes, writes one CSV row per run. Exit 1 on any discrepancy.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

import bt_random  # noqa: E402
from _common import write_csv  # noqa: E402  (bench/ is on sys.path when run as a script)

BACKENDS = ("explicit", "nusmv", "bmc")
SHORTEST = ("explicit", "nusmv")
MODES = ("symbolic", "product")
COLS = ["scene", "kind", "res", "mode", "backend", "verdict", "length", "ticks", "oracle", "oracle_ticks",
        "seconds", "states", "variables", "enumerated", "path_ok", "exec_ok", "contact_ok", "reason", "problems"]

# ---------------------------------------------------------------------------------------------- the scenes

TOML = """\
name = "differential tree {seed}"
[environment]
boxes = [{boxes}]
bounds = {{min = [0.0, 0.0, 0.0], size = 1.6}}
resolution = {res}
[robot]
radius = {radius}
[motion]
step = {step}
[behaviour]
tree = "main.xml"
start = "{start}"
motion_failure = "{failure}"
[behaviour.motions]
MoveL = {{ port = "target", path = "linear" }}
[behaviour.outcomes]
{outcomes}
[targets]
{targets}
"""


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.3f}" for x in v) + "]"


def _targets(rng: np.random.Generator, names: list[str]) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    while len(out) < len(names):
        p = rng.uniform(0.25, 1.35, 3)
        if all(np.linalg.norm(p - q) > 0.3 for q in out.values()):
            out[names[len(out)]] = p
    return out


def _boxes(rng: np.random.Generator, targets: dict[str, np.ndarray], start: str) -> list[tuple]:
    """1-2 boxes: on a target other than the start, on the way between two targets, or anywhere (likely free)."""
    out = []
    others = [n for n in targets if n != start]
    for _ in range(int(rng.integers(1, 4))):
        kind = rng.choice(["target", "between", "between", "near", "free"])
        if kind == "target":
            c = targets[others[int(rng.integers(len(others)))]]
        elif kind in ("between", "near"):
            a, b = rng.choice(list(targets), 2, replace=False)
            c = targets[a] + rng.uniform(0.3, 0.7) * (targets[b] - targets[a])
            if kind == "near":
                c = c + rng.choice([-1, 1]) * rng.uniform(0.06, 0.12) * np.array([1.0, 0.0, 0.0])
        else:
            c = rng.uniform(0.2, 1.4, 3)
        half = rng.uniform(0.04, 0.12, 3)
        lo, hi = np.clip(c - half, 0.0, 1.6), np.clip(c + half, 0.0, 1.6)
        out.append((lo, hi))
    return out


class Heavy:
    """Blackboard-heavy trees: flags f, g; ints k (0..3), m; a string s; goal (a target name) read through
    ``{goal}``; Switch on k, s and goal; ``_while`` / ``_skipIf`` on entries; SubTree ports."""

    TARGETS = ("home", "a", "b", "c")
    SCRIPTS = ("k := k < 3 ? k + 1 : 0", "f := !f", "g := k > 1", "goal := f ? 'a' : 'b'",
               "goal := k == 1 ? 'c' : goal", "s := f ? 'x' : 'y'", "m := k * 2", "goal := 'home'",
               "f := g || k == 2", "k := 0", "s := 'z'", "g := !g")
    CONDS = ("f", "g", "k < 2", "k == 1", "!f && k != 3", "goal == 'a'", "s == 'x'", "m >= 2", "f != g",
             "goal != 'c' || g")

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def pick(self, seq):  # type: ignore[no-untyped-def]
        return seq[int(self.rng.integers(len(seq)))]

    def p(self, x: float) -> bool:
        return bool(self.rng.random() < x)

    def move(self) -> bt_random.El:
        el = bt_random.El("MoveL", {"target": "{goal}" if self.p(0.5) else self.pick(self.TARGETS)})
        if self.p(0.3):
            el.attrs[self.pick(("_while", "_skipIf", "_failureIf", "_successIf"))] = self.pick(self.CONDS)
        if self.p(0.15):
            el.attrs[self.pick(("_onSuccess", "_onFailure", "_post", "_onHalted"))] = self.pick(self.SCRIPTS)
        return el

    def leaf(self, motion: bool) -> bt_random.El:
        El = bt_random.El
        k = self.pick(("script", "script", "cond", "sensor", "set", "move", "move", "move") if motion
                      else ("script", "script", "cond", "sensor", "set"))
        if k == "script":
            return El("Script", {"code": self.pick(self.SCRIPTS)})
        if k == "cond":
            return El("ScriptCondition", {"code": self.pick(self.CONDS)})
        if k == "sensor":
            return El(self.pick(("Sensor", "Grip")))
        if k == "set":
            return El("SetBlackboard", {"output_key": "goal", "value": self.pick(self.TARGETS + ("{goal}",))})
        return self.move()

    def node(self, depth: int, motion: bool = True) -> bt_random.El:
        El = bt_random.El
        if depth <= 0 or self.p(0.3):
            return self.leaf(motion)
        k = self.pick(("seq", "seq", "fallback", "switch", "ite", "repeat", "reactive", "parallel", "subtree",
                       "retry", "while"))
        if k == "seq":
            return El(self.pick(("Sequence", "SequenceWithMemory")),
                      {}, [self.node(depth - 1, motion) for _ in range(self.pick((2, 3)))])
        if k == "fallback":
            return El("Fallback", {}, [self.node(depth - 1, motion) for _ in range(2)])
        if k == "switch":
            var, cases = self.pick((("{k}", ("0", "1", "2")), ("{s}", ("x", "y", "z")),
                                    ("{goal}", ("a", "b", "c")), ("{f}", ("true", "false", "x"))))
            return El("Switch3", {"variable": var, "case_1": cases[0], "case_2": cases[1], "case_3": cases[2]},
                      [self.node(depth - 1, motion) for _ in range(4)])
        if k == "ite":
            return El("IfThenElse", {}, [El("ScriptCondition", {"code": self.pick(self.CONDS)}),
                                         self.node(depth - 1, motion), self.node(depth - 1, motion)])
        if k == "while":
            return El("WhileDoElse", {}, [El("ScriptCondition", {"code": self.pick(self.CONDS)}),
                                          self.node(depth - 1, motion), self.node(depth - 1, motion)])
        if k == "repeat":
            return El("Repeat", {"num_cycles": str(self.pick((2, 3)))},
                      [El("Sequence", {}, [El("Script", {"code": self.pick(self.SCRIPTS)}),
                                           self.node(depth - 1, motion)])])
        if k == "retry":
            return El("RetryUntilSuccessful", {"num_attempts": str(self.pick((2, 3)))}, [self.node(depth - 1, motion)])
        if k == "reactive":
            return El(self.pick(("ReactiveSequence", "ReactiveFallback")), {},
                      [El("ScriptCondition", {"code": self.pick(self.CONDS)}), self.node(depth - 1, motion)])
        if k == "parallel":
            # a script loop beside (at most) one motion: the entries change while it runs
            loop = El("Repeat", {"num_cycles": "2"}, [El("Sequence", {}, [El("Script", {"code": self.pick(self.SCRIPTS)}),
                                                                           El("Sleep", {"msec": "100"})])])
            return El("Parallel", {"success_count": "-1", "failure_count": "1"}, [loop, self.node(depth - 1, motion)])
        # a SubTree: goal remapped or literal, flag remapped
        port = "{goal}" if self.p(0.6) else self.pick(("a", "b", "c"))
        return El("SubTree", {"ID": "Go", "target": port, "flag": "{f}"}, moving=True)

    def case(self, depth: int) -> tuple[str, list[str]]:
        """The XML and the outcome types it uses."""
        init = []
        for part in ("k := 0", "f := false", "g := true", "goal := 'a'", "s := 'x'", "m := 0"):
            if self.p(0.85):
                init.append(part)
        El = bt_random.El
        while True:
            body = El("Sequence", {}, [self.node(depth) for _ in range(self.pick((2, 3, 4)))])
            if self.p(0.4):
                body = El("Repeat", {"num_cycles": str(self.pick((2, 3)))}, [body])
            if body.size() <= 30:
                break
        # entries an init left out must be set before they are read: set them all after a first motion,
        # unless the init has them (then the first motion sees the init's)
        late = [p for p in ("k := 1", "f := true", "g := false", "goal := 'c'", "s := 'y'", "m := 2")
                if p.split(" ")[0] + " :=" not in " ".join(init)]
        kids = [El("Script", {"code": "; ".join(init) or "k := 0"})]
        if late:
            kids += [El("MoveL", {"target": self.pick(self.TARGETS)}), El("Script", {"code": "; ".join(late)})]
        root = El("Sequence", {}, kids + [body])
        sub = El("Sequence", {}, [El("ScriptCondition", {"code": "flag || !flag"}),
                                  El("MoveL", {"target": "{target}", "_skipIf": "flag"}),
                                  El("Script", {"code": "flag := !flag"})])
        xml = ('<root BTCPP_format="4" main_tree_to_execute="MainTree">\n'
               f'{bt_random._tree_xml("MainTree", root)}{bt_random._tree_xml("Go", sub)}</root>\n')
        return xml, ["Sensor", "Grip"]


def scene(seed: int, kind: str, folder: Path) -> tuple[Path, str, int]:
    """Write scene ``seed`` into ``folder``: (the scenario path, its kind, its resolution); the first of its
    variants whose tree compiles (both ways) to a behaviour with a few motions."""
    from voxcegar.core.behaviour.compile import compile_behaviour
    from voxcegar.core.scenario import load_scenario
    for attempt in range(40):
        path, got, res = _scene(seed, attempt, kind, folder)
        try:
            sc = load_scenario(path)
            product = compile_behaviour(sc.behaviour_spec, symbolic=False, max_states=20_000)
        except Exception:  # noqa: BLE001 (a refused tree: the next variant)
            continue
        if sc.behaviour.n_states >= 12 and len(np.unique(product.graph.positions.round(6), axis=0)) >= 4:
            break
    return path, got, res


def _scene(seed: int, attempt: int, kind: str, folder: Path) -> tuple[Path, str, int]:
    rng = np.random.default_rng(10_000 + seed + 7919 * attempt)
    for f in folder.iterdir():
        f.unlink()
    if kind == "mixed":
        kind = "heavy" if seed % 2 else "random"
    names = ["home", "a", "b", "c"]
    targets = _targets(rng, names)
    if kind == "random":
        case = bt_random.random_case(seed + 100_003 * attempt, depth=4, max_nodes=18)
        xml = case.files["main.xml"]
        for name, text in case.files.items():
            (folder / name).write_text(text)
        outcomes = dict(case.outcomes)
        failure, start = case.motion_failure, case.start
    else:
        xml, types = Heavy(rng).case(depth=3)
        (folder / "main.xml").write_text(xml)
        outcomes = {t: str(rng.choice(["any", "any", "success", "failure"])) for t in types}
        failure, start = ("anywhere" if rng.random() < 0.2 else "never"), str(rng.choice(names))
    used = {t: o for t, o in outcomes.items() if f"<{t}" in xml or any(f"<{t}" in (folder / f).read_text()
                                                                          for f in ("subtrees.xml",)
                                                                          if (folder / f).exists())}
    res = int(rng.choice([16, 32]))
    radius = float(rng.choice([0.04, 0.06]))
    boxes = _boxes(rng, targets, start)
    text = TOML.format(seed=seed, res=res, radius=radius, step=0.15, start=start, failure=failure,
                       boxes=", ".join(f"{{min = {_fmt(lo)}, max = {_fmt(hi)}}}" for lo, hi in boxes),
                       outcomes="\n".join(f'{t} = "{o}"' for t, o in used.items()),
                       targets="\n".join(f"{n} = {_fmt(p)}" for n, p in targets.items()))
    path = folder / "scene.toml"
    path.write_text(text)
    return path, kind, res


# ---------------------------------------------------------------------------------------------- the checks

def seg_cube_distance(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Least distance from the segment a -> b to each closed cube [lo[i], hi[i]] (golden section on the convex
    distance along the segment)."""
    def d(t: np.ndarray) -> np.ndarray:
        p = a[None, :] + t[:, None] * (b - a)[None, :]
        return np.linalg.norm(np.maximum(0.0, np.maximum(lo - p, p - hi)), axis=1)
    x0, x1 = np.zeros(len(lo)), np.ones(len(lo))
    g = (np.sqrt(5) - 1) / 2
    for _ in range(60):
        m1, m2 = x1 - g * (x1 - x0), x0 + g * (x1 - x0)
        left = d(m1) < d(m2)
        x1 = np.where(left, m2, x1)
        x0 = np.where(left, x0, m1)
    return np.minimum(np.minimum(d(np.zeros(len(lo))), d(np.ones(len(lo)))), d((x0 + x1) / 2))


class Geometry:
    """The SOLID Max voxels as cubes; whether a sphere moving on a segment meets one (with a tolerance)."""

    def __init__(self, grid, radius: float) -> None:
        idx = np.argwhere(grid.occupancy)
        h = float(grid.voxel_size)
        self.lo = np.asarray(grid.translate, float) + idx * h
        self.hi = self.lo + h
        self.r = radius
        self._memo: dict[tuple, float] = {}

    def margin(self, a: np.ndarray, b: np.ndarray) -> float:
        key = (tuple(np.round(a, 9)), tuple(np.round(b, 9)))
        got = self._memo.get(key)
        if got is None:
            near = np.all((self.lo <= np.maximum(a, b) + self.r + 0.01) & (self.hi >= np.minimum(a, b) - self.r - 0.01),
                          axis=1)
            got = float(seg_cube_distance(a, b, self.lo[near], self.hi[near]).min()) - self.r if near.any() else np.inf
            self._memo[key] = got
        return got


def oracle(product, geo: Geometry, tol: float = 1e-6) -> tuple[str, int | None, bool]:
    """(verdict, fewest ticks to a contact, whether the verdict is near a boundary) over the explicit product:
    breadth first over its states; a tick u -> v has a contact when the sphere moving between their positions
    comes within the radius of a SOLID voxel (0 ticks: at the start)."""
    g = product.graph
    pos = g.positions
    close = False
    m0 = geo.margin(pos[g.start], pos[g.start])
    if m0 <= tol:
        return "unsafe", 0, abs(m0) < 1e-4
    seen, layer, depth = {g.start}, [g.start], 0
    while layer:
        depth += 1
        nxt = []
        hit = False
        for u in layer:
            for v in g.successors[u]:
                m = geo.margin(pos[u], pos[v])
                close |= abs(m) < 1e-4
                if m <= tol:
                    hit = True
                if v not in seen:
                    seen.add(v)
                    nxt.append(v)
        if hit:
            return "unsafe", depth, close
        layer = nxt
    return "safe", None, close


def tick_length(poses: list[int], n_states: int) -> int:
    """A run's ticks: the compiled behaviour's poses in it less one, plus one for a run that ends inside a
    refined step."""
    at = [p for p in poses if p < n_states]
    return len(at) - 1 + (poses[-1] >= n_states)


def path_problems(graph, poses: list[int], values: dict[str, np.ndarray]) -> list[str]:
    """The steps of the run the graph's guards and updates do not allow (``PoseGraph.moves``)."""
    out = []
    names = sorted(graph.variables)
    start = {x: int(graph.initial[x]) for x in names}
    if poses[0] != graph.start or any(int(values[x][0]) != start[x] for x in names):
        out.append(f"starts at {poses[0]} {[(x, int(values[x][0])) for x in names]}, not the start")
    for k in range(len(poses) - 1):
        here = {x: int(values[x][k]) for x in names}
        there = {x: int(values[x][k + 1]) for x in names}
        if not any(q == poses[k + 1] and new == there for _, q, new in graph.moves(poses[k], here)):
            out.append(f"step {k}: {poses[k]} {here} -> {poses[k + 1]} {there} is not a move")
            break
    return out


def execution_problems(sym, graph, poses: list[int], product) -> list[str]:
    """Is the symbolic run (positions and tick events at the compiled poses) an execution of the product?"""
    n = sym.n_states
    at = [p for p in poses if p < n]
    if poses[-1] >= n:   # ends inside a refined step: the tick it is in
        q = poses[-1]
        while q >= n:
            q = graph.successors[q][0]
        at.append(q)
    pg = product.graph
    cur = {pg.start}
    if not np.allclose(pg.positions[pg.start], sym.graph.positions[at[0]]):
        return ["the start positions differ"]
    for k in range(len(at) - 1):
        u, v = at[k], at[k + 1]
        ev = [(e["node"], e["status"]) for e in sym.ticks.get((u, v), [])]
        want = sym.graph.positions[v]
        cur = {w for s in cur for w in pg.successors[s]
               if np.allclose(pg.positions[w], want, atol=1e-9)
               and [(e["node"], e["status"]) for e in product.ticks.get((s, w), [])] == ev}
        if not cur:
            return [f"tick {k} ({u} -> {v}, events {ev}) is no tick of the explicit product"]
    return []


def contact_problems(cex, geo: Geometry, graph) -> list[str]:
    c = cex.contact
    if c is None:
        return ["UNSAFE without a contact"]
    run = cex.poses.tolist()
    if c.step >= len(run):
        return [f"contact step {c.step} past the run ({len(run)} poses)"]
    a = graph.positions[run[c.step - 1]] if c.step else graph.positions[run[0]]
    b = graph.positions[run[c.step]]
    m = geo.margin(a, b)
    if m > 1e-6:
        return [f"contact at step {c.step} is {m:.3g} m from every SOLID voxel"]
    if c.step < len(run) - 1:
        return [f"the run goes on past its contact (step {c.step} of {len(run)})"]
    return []


# ---------------------------------------------------------------------------------------------- one run

def one_run(path: str, res: int, mode: str, backend: str, timeout: float) -> dict[str, Any]:
    from voxcegar.core import plugins
    from voxcegar.core.behaviour.compile import compile_behaviour
    from voxcegar.core.loop import problem_from, run
    from voxcegar.core.scenario import load_scenario

    t0 = time.perf_counter()
    out: dict[str, Any] = {"mode": mode, "backend": backend, "problems": []}
    sc = load_scenario(path)
    try:
        product = compile_behaviour(sc.behaviour_spec, symbolic=False, max_states=20_000)
    except Exception as exc:  # noqa: BLE001
        product = None
        out["product_error"] = f"{type(exc).__name__}: {exc}"
    if mode == "product":
        if product is None:
            out.update(verdict="skipped", reason=out["product_error"])
            return out
        sc.behaviour = product
    cb = sc.behaviour
    out.update(states=cb.n_states, variables=len(cb.graph.variables), enumerated=" ".join(cb.enumerated))
    problem = problem_from(sc, res, source=path)
    b = plugins.get_backend(backend)()
    enc = plugins.get_encoding(type(b).preferred_encoding)()
    o = run(problem, b, plugins.get_refiner("single")(), enc, 2, timeout=timeout)
    out.update(verdict=o.verdict.value, reason=o.reason or "", seconds=time.perf_counter() - t0)
    if product is not None:
        geo = Geometry(problem.grid, float(sc.radius))
        verdict, ticks, close = oracle(product, geo)
        out.update(oracle=verdict, oracle_ticks=ticks, close=close)
    if o.verdict.value == "unsafe" and o.counterexample is not None:
        cex, graph = o.counterexample, o.graph
        poses = cex.poses.tolist()
        out.update(length=len(poses), ticks=tick_length(poses, cb.n_states), poses=poses,
                   values={x: v.tolist() for x, v in cex.values.items()})
        pp = path_problems(graph, poses, cex.values) if graph.variables else []
        out["path_ok"] = not pp
        out["problems"] += pp
        if mode == "symbolic" and product is not None:
            ep = execution_problems(cb, graph, poses, product)
            out["exec_ok"] = not ep
            out["problems"] += ep
        if product is not None:
            cp = contact_problems(cex, geo, graph)
            out["contact_ok"] = not cp
            out["problems"] += cp
        # the report's blackboard: each event's values are the entries' at its tick's start
        if cb.entries:
            ev = cb.behaviour_of(poses, cex.values)
            for e in ev:
                if "blackboard" not in e:
                    out["problems"].append(f"event without blackboard: {e}")
                    break
    return out


def _child(conn, *args) -> None:
    try:
        conn.send(one_run(*args))
    except BaseException as exc:  # noqa: BLE001
        conn.send({"verdict": "crash", "reason": f"{type(exc).__name__}: {exc}", "problems": [traceback.format_exc()]})
    finally:
        conn.close()


def isolated(path: str, res: int, mode: str, backend: str, timeout: float) -> dict[str, Any]:
    """one_run in its own process, killed at the time limit plus a margin (a run stuck outside the loop's
    own timeout checks)."""
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    t0 = time.perf_counter()
    p = ctx.Process(target=_child, args=(child, path, res, mode, backend, timeout))
    p.start()
    child.close()
    got: dict[str, Any] | None = None
    if parent.poll(timeout + 60):
        try:
            got = parent.recv()
        except EOFError:
            got = None
    p.join(5)
    if p.is_alive():
        p.kill()
        p.join()
    if got is None:
        got = {"mode": mode, "backend": backend, "verdict": "killed", "reason": f"no answer in {timeout + 60:g} s",
               "problems": []}
    got.setdefault("seconds", time.perf_counter() - t0)
    return got


# ---------------------------------------------------------------------------------------------- comparing

def compare(runs: list[dict[str, Any]]) -> list[str]:
    """The discrepancies among one scene's runs."""
    out = []
    decided = [r for r in runs if r["verdict"] in ("safe", "unsafe")]
    verdicts = {r["verdict"] for r in decided}
    if len(verdicts) > 1:
        out.append("verdicts disagree: " + ", ".join(f"{r['mode']}/{r['backend']}={r['verdict']}" for r in decided))
    orc = next((r for r in runs if r.get("oracle")), None)
    if orc is not None and decided and not orc.get("close"):
        if orc["oracle"] not in verdicts or len(verdicts) > 1:
            out.append(f"oracle says {orc['oracle']} ({orc.get('oracle_ticks')} ticks)")
    for r in runs:
        if r["verdict"] in ("crash", "killed"):
            out.append(f"{r['mode']}/{r['backend']}: {r['verdict']}: {r['reason']}")
        out += [f"{r['mode']}/{r['backend']}: {p}" for p in r.get("problems", [])]
    short = [r for r in decided if r["verdict"] == "unsafe" and r["backend"] in SHORTEST]
    if len({r["ticks"] for r in short}) > 1:
        out.append("shortest lengths (ticks) differ: " + ", ".join(f"{r['mode']}/{r['backend']}={r['ticks']}"
                                                                   for r in short))
    for mode in MODES:
        lens = {r["length"] for r in short if r["mode"] == mode}
        if len(lens) > 1:
            out.append(f"{mode}: shortest lengths (poses) differ: {sorted(lens)}")
    if orc is not None and short and not orc.get("close") and orc.get("oracle_ticks") is not None:
        if any(r["ticks"] != orc["oracle_ticks"] for r in short):
            out.append(f"oracle's fewest ticks {orc['oracle_ticks']}, shortest backends "
                       f"{sorted({r['ticks'] for r in short})}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=120)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--backends", default=",".join(BACKENDS))
    ap.add_argument("--kind", default="mixed", choices=("mixed", "random", "heavy"))
    ap.add_argument("--csv", default=str(HERE / "results" / "differential_bt.csv"))
    ap.add_argument("--keep", default=None, help="write the scenes here (default: a temporary folder)")
    ap.add_argument("--only", default=None, help="comma-separated scene numbers to run")
    a = ap.parse_args(argv)
    backends = a.backends.split(",")
    root = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="vxbt_"))
    t_all = time.perf_counter()
    rows: list[dict[str, Any]] = []
    bad_scenes: dict[int, list[str]] = {}
    seeds = [int(s) for s in a.only.split(",")] if a.only else list(range(a.seed, a.seed + a.scenes))
    for seed in seeds:
        folder = root / f"s{seed}"
        folder.mkdir(parents=True, exist_ok=True)
        path, kind, res = scene(seed, a.kind, folder)
        runs = []
        for mode in MODES:
            for backend in backends:
                r = isolated(str(path), res, mode, backend, a.timeout)
                r.update(scene=seed, kind=kind, res=res, mode=mode, backend=backend)
                runs.append(r)
        probs = compare(runs)
        rows += runs
        verdicts = " ".join(f"{r['mode'][0]}/{r['backend'][:3]}={r['verdict']}"
                            + (f"({r['ticks']})" if r.get("ticks") is not None else "") for r in runs)
        orc = next((r for r in runs if r.get("oracle")), {})
        print(f"[{seed}] {kind} res {res} states {runs[0].get('states')} vars {runs[0].get('variables')} "
              f"oracle {orc.get('oracle')}({orc.get('oracle_ticks')}): {verdicts} "
              f"{max(r.get('seconds', 0) for r in runs):.1f}s", flush=True)
        if probs:
            bad_scenes[seed] = probs
            for p in probs:
                print(f"    !! {p.splitlines()[-1] if 'Traceback' in p else p}", flush=True)
    # the table
    print()
    n = len(seeds)
    by = Counter((r["mode"], r["backend"], r["verdict"]) for r in rows)
    secs: dict[tuple, list[float]] = {}
    for r in rows:
        secs.setdefault((r["mode"], r["backend"]), []).append(float(r.get("seconds") or 0.0))
    print(f"differential_bt: {n} scenes ({a.kind}), backends {backends}, timeout {a.timeout:g} s, "
          f"{time.perf_counter() - t_all:.0f} s, scenes in {root}")
    print(f"  {'mode/backend':22s} {'safe':>5s} {'unsafe':>6s} {'unknown':>7s} {'other':>5s} {'mean s':>7s} {'max s':>6s}")
    for mode in MODES:
        for b in backends:
            s = secs.get((mode, b), [0.0])
            other = sum(v for (m, bb, verdict), v in by.items() if m == mode and bb == b
                        and verdict not in ("safe", "unsafe", "unknown"))
            print(f"  {mode + '/' + b:22s} {by[(mode, b, 'safe')]:5d} {by[(mode, b, 'unsafe')]:6d} "
                  f"{by[(mode, b, 'unknown')]:7d} {other:5d} {np.mean(s):7.1f} {max(s):6.1f}")
    agree = sum(1 for s in seeds if s not in bad_scenes)
    print(f"  scenes agreeing everywhere: {agree}/{n}; with a discrepancy: {len(bad_scenes)}")
    for s, probs in bad_scenes.items():
        print(f"  scene {s}: {probs[0].splitlines()[-1]}" + (f" (+{len(probs) - 1})" if len(probs) > 1 else ""))
    out = write_csv(Path(a.csv), ({**r, "problems": " | ".join(p.splitlines()[-1] for p in r.get("problems", []))}
                                  for r in rows), COLS)
    print(f"wrote {out}")
    return 1 if bad_scenes else 0


if __name__ == "__main__":
    sys.exit(main())
