"""The refinement loop (structural abstraction with selective refinement), once, for every backend.

check -> (SAFE: done) | (UNKNOWN: done) | (UNSAFE: replay the trace, locate the hit
leaf, check the violating pose at Max-res: real -> UNSAFE, spurious -> ask the
strategy what to refine, refine, check again).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from .abstraction import Abstraction, Snapshot
from .analysis import Counterexample, analyse, nearest_voxel
from .backend import Backend
from .encode import EnvView, Encoding, build_model
from .geometry import Stencil
from .grid import VoxelGrid
from .model import size_of
from .motion import PoseGraph, build_pose_graph
from .refine import RefineContext, Refiner
from .result import BackendError, CheckResult, Verdict, replay
from .scenario import Scenario


@dataclass
class Problem:
    """Everything that stays fixed across iterations: Max grid, behaviour, probe geometry."""

    name: str
    grid: VoxelGrid          # the Max grid
    graph: PoseGraph
    stencil: Stencil
    envelope: np.ndarray     # (m, 3) Max-res voxels some pose may touch
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def prepare(scenario: Scenario, grid: VoxelGrid) -> Problem:
    """Sample the motion and build the probe geometry against the Max grid ``grid``."""
    graph = build_pose_graph([(s.name, s.waypoints) for s in scenario.segments], scenario.start,
                             scenario.next, scenario.step)
    spacing = graph.max_spacing()
    spheres = scenario.spheres or [((0.0, 0.0, 0.0), scenario.radius)]
    stencil = Stencil.build(graph.positions, grid.translate, grid.voxel_size, grid.resolution,
                            list(spheres), spacing)
    warnings = list(scenario.warnings)
    lo, hi = grid.translate, grid.translate + grid.scale
    out = np.zeros(graph.n_poses, dtype=bool)
    for (offset, _), r in zip(spheres, stencil.inflated_radii):
        centre = graph.positions + np.asarray(offset)
        out |= np.any((centre - r < lo) | (centre + r > hi), axis=1)
    if out.any():
        first = int(np.argmax(out))
        seg = graph.segment_names[int(graph.segment_of[first])]
        warnings.append(f"{int(out.sum())} poses reach outside the grid (first: pose {first} of segment "
                        f"{seg!r}); space outside the grid counts as free")
    radii = ", ".join(f"{r:g}" for _, r in spheres)
    notes = [f"{graph.n_poses} poses, largest spacing {spacing:.4f} m; {len(spheres)} sphere(s) of radius {radii} m, "
             f"each inflated by {spacing / 2:.4f} m for the motion between poses"]
    return Problem(scenario.name, grid, graph, stencil, stencil.envelope(), notes, warnings)


def load_problem(path: "str | Path", max_res: Optional[int]) -> Problem:
    """Scenario file -> its Max grid (``max_res``; None = the grid's own) -> the prepared problem.

    Grid notes and warnings are kept in the problem (the CLI does the same with more care for naming).
    """
    from .environment import load_grid, max_grid, split_warnings
    from .scenario import load_scenario

    scenario = load_scenario(path)
    grid, notes = load_grid(scenario.environment)
    grid, more = max_grid(grid, max_res, str(path))
    problem = prepare(scenario, grid)
    notes, warnings = split_warnings(notes + more)
    problem.notes = notes + problem.notes
    problem.warnings += warnings
    return problem


@dataclass
class Iteration:
    index: int
    leaves: int
    leaves_in_model: int
    model_size: int
    seconds: float
    verdict: str
    length: Optional[int] = None
    pose: Optional[int] = None
    hit: Optional[dict[str, Any]] = None
    refined: list[dict[str, Any]] = field(default_factory=list)
    stats: dict[str, Any] = field(default_factory=dict)


@dataclass
class Outcome:
    verdict: Verdict
    proof: Optional[str] = None
    reason: Optional[str] = None
    counterexample: Optional[Counterexample] = None
    real_voxel: Optional[tuple[int, int, int]] = None
    iterations: list[Iteration] = field(default_factory=list)
    refinements: int = 0
    seconds: float = 0.0
    abstraction: Optional[Abstraction] = None
    snapshots: list[Snapshot] = field(default_factory=list)  # unpack as (refinements, values, leaf_res)


def _leaf_dict(abstraction: Abstraction, leaf) -> dict[str, Any]:
    lo, hi = abstraction.box(leaf)
    return {"resolution": leaf.res, "index": list(leaf.index),
            "box": [[round(v, 6) for v in lo], [round(v, 6) for v in hi]]}


def run(problem: Problem, backend: Backend, refiner: Refiner, encoding: Encoding, base: int, *,
        paper_mode: bool = False, timeout: Optional[float] = None,
        progress: Optional[Callable[[str, dict[str, Any]], None]] = None,
        snapshots: bool = False) -> Outcome:
    """Run the workflow from Base ``base`` to the Max grid of ``problem``."""
    t0 = time.perf_counter()
    a = Abstraction(problem.grid, base)
    out = Outcome(Verdict.UNKNOWN, abstraction=a)
    say = progress or (lambda kind, info: None)

    def snap() -> None:
        if snapshots:
            out.snapshots.append(a.snapshot())

    snap()
    while True:
        elapsed = time.perf_counter() - t0
        if timeout is not None and elapsed >= timeout:
            return _finish(out, t0, reason=f"timeout after {timeout:g} s ({len(out.iterations)} checks, "
                                           f"{a.refinements} refinements)")
        view = EnvView(a, problem.envelope)
        model = build_model(problem.graph, problem.stencil, view, encoding, name="voxcegar")
        it = Iteration(len(out.iterations) + 1, a.n_leaves, _leaves_in_model(view), size_of(model), 0.0, "")
        say("check", {"iteration": it.index, "leaves": it.leaves, "backend": backend.name})
        remaining = None if timeout is None else max(0.0, timeout - (time.perf_counter() - t0))
        tc = time.perf_counter()
        try:
            res: CheckResult = backend.check(model, timeout=remaining,
                                             progress=lambda info: say("backend", {"iteration": it.index, **info}))
        except BackendError as exc:
            it.seconds = time.perf_counter() - tc
            it.verdict = "error"
            out.iterations.append(it)
            return _finish(out, t0, reason=f"backend {backend.name} failed: {exc}")
        it.seconds = time.perf_counter() - tc
        it.stats = dict(res.stats)
        it.verdict = res.verdict.value
        out.iterations.append(it)
        if res.verdict is Verdict.SAFE:
            out.verdict, out.proof = Verdict.SAFE, res.proof.value  # type: ignore[union-attr]
            return _finish(out, t0)
        if res.verdict is Verdict.UNKNOWN:
            if timeout is not None and time.perf_counter() - t0 >= timeout:
                return _finish(out, t0, reason=f"timeout after {timeout:g} s ({len(out.iterations)} checks, "
                                               f"{a.refinements} refinements; last check: {res.reason})")
            return _finish(out, t0, reason=res.reason)
        try:
            trace = replay(model, res.trace)  # type: ignore[arg-type]
        except BackendError as exc:
            return _finish(out, t0, reason=f"backend {backend.name} gave a counterexample that does not "
                                           f"replay on the model: {exc}")
        cex = analyse(model, trace, problem.graph, problem.stencil, a)
        out.counterexample = cex
        it.length, it.pose, it.hit = cex.length, cex.pose, _leaf_dict(a, cex.leaf)
        say("counterexample", {"iteration": it.index, "length": cex.length, "pose": cex.pose})
        if not a.value(cex.leaf):  # the model said SOLID: encoding and abstraction disagree
            return _finish(out, t0, reason=f"internal error: hit leaf {cex.leaf} is FREE in the abstraction")
        if cex.leaf.res == a.max_res and not cex.real:  # impossible unless model and geometry disagree
            return _finish(out, t0, reason=f"internal error: the hit Max-res voxel {cex.probe_voxel} is not a "
                                           f"collision of pose {cex.pose} in the Max grid")
        if cex.leaf.res == a.max_res or (cex.real and not paper_mode):
            out.verdict = Verdict.UNSAFE
            out.real_voxel = nearest_voxel(cex, problem.graph, a)
            return _finish(out, t0)
        plan = refiner.plan(RefineContext(a, cex, problem.stencil))
        if plan.real:
            if cex.real:
                out.verdict = Verdict.UNSAFE
                out.real_voxel = nearest_voxel(cex, problem.graph, a)
                return _finish(out, t0)
            return _finish(out, t0, reason=f"strategy {refiner.name} declared a spurious counterexample "
                                           f"real ({plan.why})")
        for leaf in plan.leaves:
            if not a.is_leaf(leaf):
                return _finish(out, t0, reason=f"strategy {refiner.name} asked to split {leaf}, not a leaf")
            a.refine(leaf)
            it.refined.append(_leaf_dict(a, leaf))
        out.refinements = a.refinements
        if snapshots:
            snap()


def _leaves_in_model(view: EnvView) -> int:
    return len(view.envelope_leaves())


def _finish(out: Outcome, t0: float, reason: Optional[str] = None) -> Outcome:
    out.seconds = time.perf_counter() - t0
    if out.abstraction is not None:
        out.refinements = out.abstraction.refinements
    if out.verdict is Verdict.UNKNOWN:
        out.reason = reason or "no verdict"
    if out.verdict is not Verdict.UNSAFE:
        out.counterexample = None  # a spurious one is no answer; the iterations keep its trace
    return out
