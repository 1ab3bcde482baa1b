"""The refinement loop (structural abstraction with selective refinement), once, for every backend.

check -> (SAFE: done) | (UNKNOWN: done) | (UNSAFE: replay the trace, locate the hit
leaf, check the violating pose at Max-res: real -> UNSAFE, spurious -> ask the
strategy what to refine, refine, check again).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from collections.abc import Callable

import numpy as np

from .abstraction import Abstraction, Snapshot
from .counterexample import Counterexample, analyse
from .contact import FLOAT_TOL, Contact
from .backend import Backend
from .body import Body, SphereBody, pose_inflation
from .encode import AbstractionView, Encoding, build_model
from .geometry import Stencil, union_rows
from .grid import VoxelGrid
from .model import size_of
from .motion import MAX_POSES, PoseGraph, build_pose_graph
from .touched import poses_touching_solid
from .refine import RefineContext, RefinePlan, Refiner
from .result import BackendError, CheckResult, Verdict, replay
from .scenario import Scenario


#: motion refinement stops when a pose's inflation is below this (metres): the hit is then UNKNOWN
MOTION_TOLERANCE = 1e-4


@dataclass
class NearMiss:
    """Motion refinement cannot settle a near miss: why, and every pose as close (to set aside at once)."""

    reason: str
    grazing: list[int]


class PrepareTimeout(Exception):
    """The time limit passed while preparing the problem (sampling, probe geometry, envelope)."""

    notes: list[str] = []   # what was done to the grid so far (set by problem_from)
    max_res: int = 0


@dataclass
class Problem:
    """Everything fixed before the first check: Max grid, behaviour, probe geometry.

    The loop refines the motion (graph, stencil, envelope) on its own copy, so a problem can be
    run many times."""

    name: str
    grid: VoxelGrid          # the Max grid
    graph: PoseGraph
    stencil: Stencil
    _envelope: np.ndarray | None  # (m, 3) Max-res voxels some pose may touch; None: not computed yet
    body: Body = field(default_factory=lambda: SphereBody([((0.0, 0.0, 0.0), 0.0)]))
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    #: a behaviour tree's compiled model (core.behaviour.compile.CompiledBehaviour): the report names its ticks
    behaviour: Any = None
    #: and its expanded tree (core.behaviour.tree.BtNode): the report's words say which branch ran
    behaviour_tree: Any = None

    @property
    def envelope(self) -> np.ndarray:
        """(m, 3) the Max-res voxels some pose may touch (the probe encodings need it; computed when first
        asked for an arm, whose ``touched`` encoding does without)."""
        if self._envelope is None:
            self._envelope = self.stencil.envelope(occupancy=self.grid.occupancy)
        return self._envelope

    @property
    def clearance(self) -> float:
        """Metres kept from every SOLID voxel (the stencil's: one place holds it)."""
        return self.stencil.clearance


def prepare(scenario: Scenario, grid: VoxelGrid, deadline: float | None = None, *,
            envelope: bool = True) -> Problem:
    """Sample the motion and build the probe geometry against the Max grid ``grid``.

    ``deadline`` (time.perf_counter seconds): :class:`PrepareTimeout` when it passes. ``envelope=False``: leave
    the swept envelope to be computed when first asked for (the ``touched`` encoding never asks)."""
    body = body_of(scenario)
    compiled = getattr(scenario, "behaviour", None)
    if compiled is not None:  # a behaviour tree: its compiled states are the poses (the loop refines a copy)
        graph = compiled.graph.copy()
    else:
        graph = build_pose_graph([(s.name, s.waypoints) for s in scenario.segments], scenario.start,
                                 scenario.next, scenario.step, **body_sampling(body, scenario.step))
    inflation = body.inflation(graph.configs, graph.edges(), graph.n_poses)                 # (S, P)
    clearance = float(getattr(scenario, "clearance", 0.0))
    centres = body.centres(graph.configs)                                                   # (S, P, 3)
    stencil = Stencil.from_centres(centres, body.radii, inflation, grid.translate, grid.voxel_size,
                                   grid.resolution, clearance,
                                   present=body.present(graph.segment_of, graph.segment_names, graph.successors))
    if isinstance(body, SphereBody):
        stencil.offsets_m = [tuple(float(v) for v in o) for o in body.offsets]  # type: ignore[misc]
    warnings = list(scenario.warnings)
    lo, hi = grid.translate, grid.translate + grid.scale
    reach = (body.radii[:, None] + clearance + inflation)[..., None]
    out = np.any((centres - reach < lo) | (centres + reach > hi), axis=(0, 2))
    if out.any():
        first = int(np.argmax(out))
        seg = graph.segment_names[int(graph.segment_of[first])]
        warnings.append(f"{int(out.sum())} poses reach outside the grid with their spheres inflated for the motion "
                        f"(first: pose {first} of segment {seg!r}); space outside the grid counts as free")
    swept = None
    if isinstance(body, SphereBody) and envelope:
        try:
            swept = stencil.envelope(occupancy=grid.occupancy, deadline=deadline)
        except TimeoutError:
            raise PrepareTimeout("preparing the probe geometry") from None
    notes = [body_note(body, graph, inflation)]
    if clearance:
        notes.append(f"clearance {clearance:g} m: a distance of at most this from a SOLID voxel is a violation")
    if stencil.exact:
        notes.append(f"{len(stencil.exact)} pose row(s) use the exact sphere test where the sub-voxel one was loose "
                     f"against a SOLID voxel")
    spec = getattr(scenario, "behaviour_spec", None)
    return Problem(scenario.name, grid, graph, stencil, swept, body, notes, warnings, compiled,
                   None if spec is None else spec.tree)


def body_of(scenario: Scenario) -> Body:
    """The robot of a validated scenario: an arm (``robot.urdf``) or the gripper of spheres."""
    arm = getattr(scenario, "arm", None)
    if arm is not None:
        return arm
    return SphereBody(scenario.spheres or [((0.0, 0.0, 0.0), scenario.radius)])


def body_sampling(body: Body, step: float) -> dict[str, Any]:
    """How the robot's segments are sampled (an arm: in joint space, by its motion bound)."""
    sampling = getattr(body, "sampling", None)
    return {} if sampling is None else sampling(step)


def body_note(body: Body, graph: PoseGraph, inflation: np.ndarray) -> str:
    """What the robot is, in the report's notes."""
    most = float(inflation.max()) if inflation.size else 0.0
    if isinstance(body, SphereBody):
        radii = ", ".join(f"{r:g}" for r in body.radii)
        return (f"{graph.n_poses} poses, largest spacing {graph.max_spacing():.4f} m; {body.n_spheres} sphere(s) of "
                f"radius {radii} m, each inflated by half the longest step into or out of its pose (at most "
                f"{most:.4f} m) for the motion between poses")
    return (f"{graph.n_poses} poses; {body.describe()}; each sphere inflated by half its own longest motion bound "
            f"into or out of its pose (at most {most:.4f} m) for the motion between poses")


def problem_from(scenario: Scenario, max_res: int | None, *, source: str, max_source: str | None = None,
                 base: int | None = None, base_source: str | None = None,
                 deadline: float | None = None, envelope: bool = True) -> Problem:
    """A validated scenario -> its Max grid (``max_res``; None = the grid's own) -> the prepared problem.

    The one way there, for the CLI, sweeps, benchmarks and tests. ``source`` names the scenario file in
    messages (``max_source``/``base_source``: where verify.max / verify.base came from, e.g. "command line");
    ``base`` is checked against the Max grid before anything large is built. Bad input is an InputError
    naming the file; :class:`PrepareTimeout` (with the notes so far) when ``deadline`` passes. ``envelope``: as
    for :func:`prepare`."""
    from .environment import load_grid, max_grid, split_warnings
    from .errors import InputError
    from .geometry import StencilError
    from .motion import MotionError

    grid, notes = load_grid(scenario.environment, source=source)
    grid, more = max_grid(grid, max_res, max_source or source)
    notes, warnings = split_warnings(notes + more)
    if base is not None and base > grid.resolution:
        raise InputError(f"{base_source or source}: verify.base = {base}: above Max-resolution {grid.resolution}")
    try:
        problem = prepare(scenario, grid, deadline=deadline, envelope=envelope)
    except MotionError as exc:
        raise InputError(f"{source}: {exc}") from None
    except StencilError as exc:
        raise InputError(f"{source}: robot: {exc}") from None
    except PrepareTimeout as exc:
        exc.notes, exc.max_res = notes, grid.resolution
        raise
    problem.notes = notes + problem.notes
    problem.warnings += warnings
    return problem


def load_problem(path: str | Path, max_res: int | None) -> Problem:
    """Scenario file -> the prepared problem at Max ``max_res`` (None = the grid's own)."""
    from .scenario import load_scenario
    return problem_from(load_scenario(path), max_res, source=str(path))


@dataclass
class Iteration:
    index: int
    leaves: int
    leaves_in_model: int
    model_size: int
    seconds: float
    verdict: str
    length: int | None = None
    pose: int | None = None
    hit: dict[str, Any] | None = None
    refined: list[dict[str, Any]] = field(default_factory=list)   # abstract voxels split
    motion: list[dict[str, Any]] = field(default_factory=list)    # motion / exactness refinements
    stats: dict[str, Any] = field(default_factory=dict)


@dataclass
class Outcome:
    verdict: Verdict
    proof: str | None = None
    reason: str | None = None
    counterexample: Counterexample | None = None
    iterations: list[Iteration] = field(default_factory=list)
    refinements: int = 0
    motion_refinements: int = 0
    cover_refinements: int = 0   # cover spheres split (an arm's links)
    seconds: float = 0.0
    abstraction: Abstraction | None = None
    snapshots: list[Snapshot] = field(default_factory=list)  # the abstraction after each refinement
    graph: PoseGraph | None = None      # the behaviour as refined by the loop (poses the report names)
    stencil: Stencil | None = None
    body: Body | None = None            # the robot as refined by the loop (an arm's cover may be finer)

    @property
    def contact(self) -> Contact | None:
        return None if self.counterexample is None else self.counterexample.contact

    @property
    def real_voxel(self) -> tuple[int, int, int] | None:
        """The contacted Max-res voxel of an UNSAFE outcome."""
        return None if self.contact is None else self.contact.voxel


def leaf_dict(abstraction: Abstraction, leaf) -> dict[str, Any]:
    lo, hi = abstraction.box(leaf)
    return {"resolution": leaf.res, "index": list(leaf.index),
            "box": [[round(v, 6) for v in lo], [round(v, 6) for v in hi]]}



def _plugin_error(during: str, obj: Any, exc: Exception) -> Exception:
    """An exception raised inside a third-party plugin becomes a PluginError naming it (exit 4);
    inside a built-in it is our own bug and stays what it is (exit 6)."""
    from . import plugins
    if plugins.is_builtin(obj):
        return exc
    return plugins.failure(obj, during, exc)


# long on purpose: the loop itself in order (check, confirm, refine the voxels or the motion); the steps are helpers
def run(problem: Problem, backend: Backend, refiner: Refiner, encoding: Encoding, base: int, *,
        paper_mode: bool = False, timeout: float | None = None, started: float | None = None,
        progress: Callable[[str, dict[str, Any]], None] | None = None,
        snapshots: bool = False, motion_tolerance: float = MOTION_TOLERANCE) -> Outcome:
    """Run the workflow from Base ``base`` to the Max grid of ``problem``.

    ``timeout`` seconds counts from ``started`` (time.perf_counter; default now), so a caller can
    include its loading and preparation. Two refinements go through this one loop: structural (split
    the abstract voxel a spurious counterexample hit, through the strategy) and behavioural (cut the
    steps around a pose whose hit is only within the motion inflation, or make its sphere test exact).
    """
    _require(backend)
    t0 = time.perf_counter()
    start = t0 if started is None else started
    a = Abstraction(problem.grid, base)
    rows = getattr(encoding, "layout", "probe") == "rows"  # per-row lists: no envelope, no probe rows
    from .backend import SHORTEST
    shortest = SHORTEST in getattr(backend, "capabilities", frozenset())
    graph, stencil = problem.graph.copy(), problem.stencil.copy()
    envelope = np.zeros((0, 3), dtype=np.int64) if rows else problem.envelope
    body = problem.body.copy()
    out = Outcome(Verdict.UNKNOWN, abstraction=a, graph=graph, stencil=stencil, body=body)
    say = progress or (lambda *_: None)

    def timed_out() -> bool:
        return timeout is not None and time.perf_counter() - start >= timeout

    def timeout_reason(extra: str = "") -> str:
        aside = f"; before that: {unresolved[min(unresolved)]}" if unresolved else ""
        return (f"timeout after {timeout:g} s (the limit you gave; {len(out.iterations)} checks, "
                f"{a.refinements} voxel and {out.motion_refinements} motion refinements{extra}){aside}")

    def snap() -> None:
        if snapshots:
            out.snapshots.append(a.snapshot())

    unresolved: dict[int, str] = {}  # pose -> why its near miss could not be settled
    snap()
    while True:
        if timed_out():
            return _finish(out, t0, reason=timeout_reason())
        view = AbstractionView(a, envelope)
        model = build_model(graph, stencil, view, encoding, name="voxcegar")
        listed = model.meta.get("leaves_listed")
        it = Iteration(len(out.iterations) + 1, a.n_leaves, _leaves_in_model(view) if listed is None else listed,
                       size_of(model), 0.0, "")
        say("check", {"iteration": it.index, "leaves": it.leaves, "backend": backend.name})
        remaining = None if timeout is None else max(0.0, timeout - (time.perf_counter() - start))
        res = _check(backend, model, it, remaining, say)
        out.iterations.append(it)
        if isinstance(res, str):
            return _finish(out, t0, reason=res)
        if res.verdict is not Verdict.UNSAFE:
            late = timeout_reason(f"; last check: {res.reason}") if timed_out() else None
            return _finish(out, t0, reason=_no_counterexample(out, res, unresolved, late))
        try:
            trace = replay(model, res.trace)  # type: ignore[arg-type]
        except BackendError as exc:
            return _finish(out, t0, reason=f"backend {backend.name} gave a counterexample that does not "
                                           f"replay on the model: {exc}")
        cex = analyse(model, trace, graph, stencil, a, body, shortest)
        out.counterexample = cex
        it.length, it.pose, it.hit = cex.length, cex.pose, leaf_dict(a, cex.leaf)
        say("counterexample", {"iteration": it.index, "length": cex.length, "pose": cex.pose})
        broken = _inconsistent(cex, a)
        if broken:
            return _finish(out, t0, reason=broken)
        at_max = cex.leaf.res == a.max_res
        if cex.real and (at_max or not paper_mode):
            out.verdict = Verdict.UNSAFE
            return _finish(out, t0)
        if not at_max:
            step, why = _structural(refiner, a, cex, stencil, it, rows)
            if step == "unknown":
                return _finish(out, t0, reason=why)
            if step == "refined":
                out.refinements = a.refinements
                snap()
                continue
            if cex.real:  # paper mode: the strategy proved the hit cannot be refined away
                out.verdict = Verdict.UNSAFE
                return _finish(out, t0)
            if not len(cex.max_voxels):
                return _finish(out, t0, reason=f"strategy {refiner.name!r} declared a spurious counterexample real "
                                               f"({why}), but no voxel the pose touches is SOLID at "
                                               f"Max-resolution")
            # a touched voxel SOLID at Max (in the hit leaf or another one at this pose): the motion or the
            # cover decides
        # a SOLID Max voxel is hit, but the exact robot does not touch it: refine its cover, or the motion
        g = problem.grid
        if rows or not stencil.loose_rows(np.array([cex.pose]), g.occupancy):
            h = _inflation_at(stencil, cex.pose)
            split = body.refine_cover(graph.configs[cex.pose], cex.sphere, h, stencil.clearance, g.occupancy,
                                      g.translate, g.voxel_size, motion_floor=motion_tolerance)
            if split:
                part = body.owners[min(cex.sphere, body.n_spheres - 1)]
                stencil, envelope = _rebuild(problem, body, graph, stencil, unresolved, envelope=not rows)
                out.stencil = stencil
                it.motion.append({"kind": "cover", "pose": cex.pose, "part": part, "spheres_split": split,
                                  "spheres": body.n_spheres})
                out.cover_refinements += split
                continue
        moved = _refine_motion(problem, body, graph, stencil, envelope, cex, it, motion_tolerance, rows, a,
                               encoding)
        if isinstance(moved, NearMiss):
            # before it goes aside: the part's exact shape, grown by its inflation, may be shown clear at the
            # pose (the cover is what comes near); then its spheres touch nothing there. One pose per check, so
            # only where the cover and the motion are spent, not as the first choice
            g = problem.grid
            dropped = body.clear_at(cex.pose, graph.configs[cex.pose], cex.sphere, _inflation_at(stencil, cex.pose),
                                    stencil.clearance, g.occupancy, g.translate, g.voxel_size,
                                    motion_floor=motion_tolerance)
            if dropped:
                stencil.drop_rows(dropped, cex.pose)
                it.motion.append({"kind": "clear", "pose": cex.pose, "part": body.owners[dropped[0]],
                                  "spheres": len(dropped)})
                continue
            if cex.pose in unresolved:
                return _finish(out, t0, reason=moved.reason)
            # this pose and every other as close below the tolerance go aside at once, not one check each
            aside = [cex.pose] + [q for q in moved.grazing if q not in unresolved and q != cex.pose]
            _set_aside(aside, moved.reason, unresolved, stencil, problem.grid.occupancy, it)
            continue
        envelope = moved
        out.motion_refinements += sum(1 for m in it.motion if m["kind"] == "motion")


def _require(backend: Backend) -> None:
    """Fail at selection, before any work, when the backend cannot check the collision model."""
    from .backend import LOOP_NEEDS, missing_capabilities
    from .errors import PluginError
    lacks = missing_capabilities(backend, LOOP_NEEDS)
    if lacks:
        raise PluginError(f"backend {backend.name!r} cannot check the collision model: it lacks {', '.join(lacks)}")


def _inconsistent(cex: Counterexample, a: Abstraction) -> str | None:
    """Why a replayed counterexample contradicts the abstraction (a bug in an encoding), or None."""
    if not a.value(cex.leaf):  # the model said SOLID: encoding and abstraction disagree
        return f"internal error: hit leaf {cex.leaf} is FREE in the abstraction"
    if cex.leaf.res == a.max_res and not a.grid.occupancy[cex.probe_voxel]:
        return f"internal error: the hit Max-res voxel {cex.probe_voxel} is FREE in the Max grid"
    return None


def _no_counterexample(out: Outcome, res: CheckResult, unresolved: dict[int, str],
                       late: str | None) -> str | None:
    """A check without a counterexample: SAFE (setting ``out``) and None, or the UNKNOWN reason."""
    if res.verdict is Verdict.UNKNOWN:
        return late or res.reason
    if unresolved:  # the proof left out near misses it could not settle: no SAFE
        return (f"{unresolved[min(unresolved)]}; the rest of the behaviour has no contact "
                f"({len(unresolved)} such pose(s) left out)")
    out.verdict, out.proof = Verdict.SAFE, res.proof.value  # type: ignore[union-attr]  # SAFE has a proof
    return None


def _set_aside(poses: list[int], why: str, unresolved: dict[int, str], stencil: Stencil, occ: np.ndarray,
               it: Iteration) -> None:
    """Near misses below the tolerance: SAFE is out of reach, but a real contact elsewhere may still be
    found (UNSAFE needs an exact contact, so leaving these poses' inflation out cannot make one up)."""
    for p in poses:
        unresolved[p] = why
    arr = np.array(poses, dtype=np.int64)
    stencil.set_inflation(arr, np.zeros(len(arr)))
    stencil.make_exact(stencil.loose_rows(arr, occ))  # their smaller radius may make rows loose: all now
    it.motion.append({"kind": "unresolved", "pose": poses[0], "poses": len(poses), "reason": why})


def _check(backend: Backend, model: Any, it: Iteration, remaining: float | None,
           say: Callable[[str, dict[str, Any]], None]) -> CheckResult | str:
    """One check, recorded in ``it``; the result, or why the backend failed (never a verdict)."""
    tc = time.perf_counter()
    try:
        res: CheckResult = backend.check(model, timeout=remaining,
                                         progress=lambda info: say("backend", {"iteration": it.index, **info}))
    except BackendError as exc:
        it.seconds, it.verdict = time.perf_counter() - tc, "error"
        return f"backend {backend.name} failed: {exc}"
    except Exception as exc:  # a bug inside a plugin: name it
        raise _plugin_error("check", backend, exc) from exc
    it.seconds = time.perf_counter() - tc
    it.stats = dict(res.stats)
    it.verdict = res.verdict.value
    return res


def _structural(refiner: Refiner, a: Abstraction, cex: Counterexample, stencil: Stencil,
                it: Iteration, exact: bool = False) -> tuple[str, str]:
    """Ask the strategy and split what it names: ("refined", ""), ("unknown", why) when its plan is
    unusable, or ("real", why) when it says no structural refinement can free the hit."""
    try:
        plan = refiner.plan(RefineContext(a, cex, stencil, exact))
    except Exception as exc:
        raise _plugin_error("plan", refiner, exc) from exc
    if not isinstance(plan, RefinePlan):
        raise _plugin_error("plan", refiner, TypeError(f"returned {type(plan).__name__}, not a RefinePlan"))
    if plan.real:
        return "real", plan.why
    if not plan.leaves:
        return "unknown", (f"strategy {refiner.name!r} returned an empty refinement plan for a spurious "
                           f"counterexample (pose {cex.pose}, hit {cex.leaf.res}:{cex.leaf.index})")
    for leaf in plan.leaves:
        if not a.is_leaf(leaf):
            return "unknown", f"strategy {refiner.name!r} asked to split {leaf}, not a leaf"
        a.refine(leaf)
        it.refined.append(leaf_dict(a, leaf))
    return "refined", ""


def _rebuild(problem: Problem, body: Body, graph: PoseGraph, old: Stencil, unresolved: dict[int, str],
             envelope: bool = True) -> tuple[Stencil, np.ndarray]:
    """The probe geometry and envelope anew, after the robot's spheres changed (a cover refinement); the poses
    set aside keep no inflation."""
    g = problem.grid
    cfg = graph.configs
    present = body.present(graph.segment_of, graph.segment_names, graph.successors)
    origin = body.sphere_origin
    if (not envelope and origin is not None and len(origin) == body.n_spheres and old.n_poses == graph.n_poses
            and np.array_equal(np.asarray(old.radii)[np.maximum(origin, 0)][origin >= 0], body.radii[origin >= 0])):
        # only the new spheres' rows are computed; the kept ones are the old stencil's (the same numbers)
        new = np.flatnonzero(origin < 0)
        edges = graph.edges()
        half = body.half_bounds(cfg, edges)
        top = half.max(axis=1) if half.shape[1] else np.zeros(body.n_spheres)
        stencil = old.with_spheres(origin, body.radii, body.centres(cfg, new),
                                   pose_inflation(half[new], edges, graph.n_poses), top,
                                   None if present is None else present[new])
    else:
        stencil = Stencil.from_centres(body.centres(cfg), body.radii, body.inflation(cfg, graph.edges(), graph.n_poses),
                                       g.translate, g.voxel_size, g.resolution, old.clearance, present=present)
    if unresolved:
        aside = np.array(sorted(unresolved), dtype=np.int64)
        stencil.set_inflation(aside, np.zeros(len(aside)))
    return stencil, (stencil.envelope(occupancy=g.occupancy) if envelope else np.zeros((0, 3), dtype=np.int64))


def _refine_motion(problem: Problem, body: Body, graph: PoseGraph, stencil: Stencil, envelope: np.ndarray,
                   cex: Counterexample, it: Iteration, tolerance: float, rows: bool,
                   abstraction: Abstraction, encoding: Encoding | None = None) -> np.ndarray | NearMiss:
    """Behavioural refinement after a SOLID Max voxel was hit without an exact contact; returns the
    new envelope, or the near miss it cannot settle.

    If the pose's sub-voxel test was loose there, its rows become exact. Else the motion is resampled,
    once for the whole behaviour: every step into or out of a pose touching a SOLID voxel is bisected
    until each part's half-length is below 0.95 of its own exact margin (how far its robot stays beyond
    radius + clearance from every SOLID voxel; docs/geometry.md). Steps with a contact into or out of the
    counterexample's pose are halved, so that pose progresses.
    """
    g = problem.grid
    p = cex.pose
    occ = g.occupancy
    loose = [] if rows else stencil.loose_rows(np.array([p]), occ)
    if loose:  # and every other row as loose, at once
        loose = sorted(set(loose) | set(stencil.loose_rows(_poses_touching_solid(stencil, occ), occ)))
        stencil.make_exact(loose)
        it.motion.append({"kind": "exact", "pose": p, "rows": len(loose)})
        return envelope  # exact rows touch fewer voxels: the envelope stays a cover
    cfg = graph.configs
    h = body.inflation(cfg, graph.edges(), graph.n_poses)
    # the steps at poses whose spheres touch a SOLID voxel (exactly: a step between two poses that touch none
    # holds no contact, the inflation covers it)
    touched = getattr(encoding, "rows", None) if rows else None  # the per-row lists, already up to date
    lists = touched(stencil, abstraction) if touched is not None else None
    hit_poses = poses_touching_solid(stencil, abstraction, lists=lists)  # only the listed rows can touch
    parts: dict[tuple[int, int], int | list[float]] = {}
    focus_gap, focus_voxel = np.inf, cex.probe_voxel
    contact_tol = FLOAT_TOL * (1.0 + max(stencil.radii) + stencil.clearance)
    budget = [MAX_POSES - graph.n_poses]
    settled: dict[int, bool] = {}  # pose -> every step at it is as fine as the tolerance allows, and misses
    for (a, b) in graph.edges_of(hit_poses.tolist()):
        ca, cb = cfg[a], cfg[b]
        seg_b = graph.segment_names[int(graph.segment_of[b])]
        gap, voxel = body.step_margin(ca, cb, stencil.clearance, g.occupancy, g.translate, g.voxel_size, seg_b)
        if p in (a, b) and gap < focus_gap:
            focus_gap, focus_voxel = gap, voxel
        half = _half_bound(body, ca, cb)
        grazes = contact_tol < gap <= tolerance and half < 0.95 * tolerance + 1e-12
        for q in (a, b):
            settled[q] = settled.get(q, True) and grazes
        if gap > contact_tol:
            cuts = _adaptive_cuts(body, stencil, g, ca, cb, gap, 0.0, 1.0, tolerance, budget, seg_b)
            if cuts:
                parts[(a, b)] = cuts
        elif p in (a, b) and half > tolerance:
            parts[(a, b)] = 2  # a contact step at the pose: halve it, so the pose progresses
    grazing = [q for q in hit_poses.tolist() if settled.get(q)]
    if budget[0] < 0:
        return NearMiss(f"motion refinement would need more than {MAX_POSES} poses to resolve the near misses "
                        f"around pose {p}", grazing)
    if not any(p in e for e in parts):
        seg = graph.segment_names[int(graph.segment_of[p])]
        # the bound along the steps is the cover's (an arm's is below the shape's): say where the shape itself is
        shape = body.exact_margin(cfg[p], stencil.clearance, g.occupancy, g.translate, g.voxel_size,
                                  max(tolerance, g.voxel_size), sphere=cex.sphere)  # the hit sphere's part
        at = "" if shape is None else (f"; at the pose itself {shape[1]!r} is {shape[0] * 1000:.4g} mm from "
                                       f"Max-res voxel {list(shape[2])}")
        return NearMiss(f"within {max(focus_gap, 0.0) * 1000:.4g} mm of contact near pose {p} of segment {seg!r} "
                        f"(Max-res voxel {list(focus_voxel)}{at}): below the motion tolerance of {tolerance:g} m, "
                        f"so neither contact nor clearance can be shown", grazing)
    n_before = graph.n_poses
    new = graph.resample(parts, None if graph.joints is None else body.point)
    cfg = graph.configs
    h2 = body.inflation(cfg, graph.edges(), graph.n_poses)
    present = body.present(graph.segment_of, graph.segment_names, graph.successors)
    stencil.add_poses(body.centres(cfg[n_before:]), h2[:, n_before:],
                      None if present is None else present[:, n_before:])
    changed = np.flatnonzero(np.any(h2[:, :n_before] != h, axis=0))
    if len(changed):
        stencil.set_inflation(changed, h2[:, changed])
        if not rows:
            stencil.make_exact(stencil.loose_rows(changed, occ))  # a smaller radius can make a row loose
    seg = graph.segment_names[int(graph.segment_of[p])]
    it.motion.append({"kind": "motion", "pose": p, "segment": seg, "steps_cut": len(parts), "poses_added": len(new),
                      "inflation": [round(float(h[:, p].max()), 9), round(float(h2[:, p].max()), 9)],
                      "miss_distance": round(float(focus_gap), 9)})
    # the old envelope stays a cover of the old poses (their inflation only shrank); add the new poses'
    if rows:
        return envelope
    more = stencil.envelope(np.array(new), occupancy=occ)
    return union_rows(envelope, more, g.resolution)


def _inflation_at(stencil: Stencil, pose: int) -> np.ndarray:
    """(S,) metres: each sphere's inflation at ``pose`` as its row holds it (negative: absent there)."""
    return stencil.rho[:, pose] * stencil.voxel_size - np.asarray(stencil.radii) - stencil.clearance


def _half_bound(body: Body, ca: np.ndarray, cb: np.ndarray) -> float:
    """Half the longest motion bound of any sphere along the step ca -> cb (metres): its largest inflation."""
    return 0.5 * float(body.step_bounds(ca[None], cb[None]).max())


def _poses_touching_solid(stencil: Stencil, occ: np.ndarray) -> np.ndarray:
    """Poses whose (inflated) spheres touch a SOLID voxel of the Max grid ``occ``."""
    from .counterexample import touching_solid
    return np.asarray(touching_solid(stencil, occ, range(stencil.n_poses)), dtype=np.int64)


def _adaptive_cuts(body: Body, stencil: Stencil, g: VoxelGrid, ca: np.ndarray, cb: np.ndarray, gap: float,
                   t0: float, t1: float, tolerance: float, budget: list[int], segment: str | None = None,
                   depth: int = 0) -> list[float]:
    """Fractions in (t0, t1) at which to cut the step ca -> cb (its part t0..t1) so that every part's half motion
    bound is below 0.95 of its own margin (no finer than ``tolerance``): then the inflation of every pose on it
    stays below its distance to the SOLID voxels (docs/geometry.md). Bisection: fine only near the miss."""
    a, b = ca + t0 * (cb - ca), ca + t1 * (cb - ca)
    half = _half_bound(body, a, b)
    if half < 0.95 * max(gap, tolerance) or depth > 48 or budget[0] < 0:
        return []
    tm = 0.5 * (t0 + t1)
    budget[0] -= 1
    m = ca + tm * (cb - ca)
    args = (stencil.clearance, g.occupancy, g.translate, g.voxel_size)
    gl, _ = body.step_margin(a, m, *args, segment)
    gr, _ = body.step_margin(m, b, *args, segment)
    return (_adaptive_cuts(body, stencil, g, ca, cb, max(gl, gap), t0, tm, tolerance, budget, segment, depth + 1)
            + [tm] + _adaptive_cuts(body, stencil, g, ca, cb, max(gr, gap), tm, t1, tolerance, budget, segment,
                                    depth + 1))


def _solid_in_leaf(cex: Counterexample, a: Abstraction | None) -> np.ndarray:
    """(n, 3): the Max voxels the pose touches that are SOLID, inside the hit leaf (all of them if ``a`` is None)."""
    v = cex.max_voxels
    if a is None or not len(v):
        return v
    s = a.max_res // cex.leaf.res
    return v[(v // s == np.asarray(cex.leaf.index)).all(axis=1)]


def _leaves_in_model(view: AbstractionView) -> int:
    return len(view.envelope_leaves())


def _finish(out: Outcome, t0: float, reason: str | None = None) -> Outcome:
    out.seconds = time.perf_counter() - t0
    if out.abstraction is not None:
        out.refinements = out.abstraction.refinements
    if out.verdict is Verdict.UNKNOWN:
        out.reason = reason or "no verdict"
    if out.verdict is not Verdict.UNSAFE:
        out.counterexample = None  # a spurious one is no answer; the iterations keep its trace
    return out
