"""From a backend's trace to a counterexample in world terms, and the Max-res check."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .abstraction import Abstraction, Leaf
from .body import Body
from .contact import Contact
from .geometry import Stencil
from .model import Model, evaluate
from .motion import PoseGraph
from .result import Trace
from .touched import poses_touching_solid, solid_voxels_at


@dataclass
class Counterexample:
    """A run of the robot ending in a (possibly spurious) collision.

    steps       : per state, {pose, segment, position (metres)}
    probe_voxel : the Max-res voxel the checker probed at the last step
    leaf        : the abstract voxel (leaf) containing it, which the model saw as SOLID
    max_voxels  : touched Max-res voxels that are SOLID at the last pose (the over-approximation's view)
    contact     : the first exact contact along the run against the Max grid, or None (spurious)
    values      : the graph's variables (a behaviour tree's blackboard) per state: name -> (k,) int
    """

    poses: np.ndarray             # (k,) int, the run's pose ids
    graph: PoseGraph              # what the ids mean (existing ids never change: steps can be made later)
    probe_voxel: tuple[int, int, int]
    leaf: Leaf
    leaf_box: tuple[list[float], list[float]]
    max_voxels: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))
    invariant: str = "no_collision"
    sphere: int = 0  # which of the gripper's spheres the probe belonged to
    contact: Contact | None = None
    values: dict[str, np.ndarray] = field(default_factory=dict)
    _steps: list[dict[str, Any]] | None = field(default=None, repr=False)

    @property
    def steps(self) -> list[dict[str, Any]]:
        """Per state, {pose, segment, position (metres)[, joints]}: made when first asked for (the loop
        needs only the poses of each spurious run; the report the steps of the last)."""
        if self._steps is None:
            self._steps = step_dicts(self.graph, self.poses.tolist())
        return self._steps

    @property
    def length(self) -> int:
        return len(self.poses)

    @property
    def pose(self) -> int:
        return int(self.poses[-1])

    @property
    def real(self) -> bool:
        """The run really touches a SOLID Max voxel (exactly, along the motion)."""
        return self.contact is not None


def step_dicts(graph: PoseGraph, poses: list[int]) -> list[dict[str, Any]]:
    """Each step of a run as the report gives it: pose id, segment, position (metres), an arm's joints."""
    idx = np.asarray(poses, dtype=np.int64)
    names = graph.segment_names
    segs = graph.segment_of[idx].tolist()
    pos = np.round(graph.positions[idx], 6).tolist()
    jnt = np.round(graph.joints[idx], 9).tolist() if graph.joints is not None else None
    out = []
    for k, p in enumerate(idx.tolist()):
        d: dict[str, Any] = {"pose": p, "segment": names[segs[k]], "position": pos[k]}
        if jnt is not None:
            d["joints"] = jnt[k]
        out.append(d)
    return out


def analyse(model: Model, trace: Trace, graph: PoseGraph, stencil: Stencil,
            abstraction: Abstraction, body: Body, shortest: bool = False) -> Counterexample:
    """Read pose and probe from a replayed trace and locate the hit leaf; confirm the contact.

    ``shortest``: the backend gives shortest counterexamples (then only the run's last step is searched)."""
    pose_var = model.meta["pose_var"]
    run = trace.columns([pose_var])[pose_var].astype(np.int64)
    last = trace.last()
    env = {n: np.int64(v) for n, v in last.items()}
    probe = tuple(int(evaluate(model.defines[n], env, model)) for n in model.meta["probe_voxel"])
    leaf = abstraction.leaf_of(probe)  # type: ignore[arg-type]
    cex = Counterexample(run, graph, probe, leaf, abstraction.box(leaf), invariant=trace.invariant)  # type: ignore[arg-type]
    if graph.variables:
        cex.values = trace.columns(sorted(graph.variables))
    sph = model.meta.get("sphere_input")
    if sph in model.defines:  # the per-pose lists: the sphere is the entry's
        cex.sphere = int(evaluate(model.defines[sph], env, model))
    else:
        cex.sphere = int(last[sph]) if sph else 0
    # the SOLID Max voxels the model's own test touches at the pose: exact for per-row lists, probes else
    cex.max_voxels = (solid_voxels_at(stencil, abstraction, cex.pose) if model.meta.get("layout") == "rows"
                      else stencil.colliding_voxels(cex.pose, abstraction.grid.occupancy))
    g = abstraction.grid
    poses = run.tolist()

    def contact_of(run: list[int]) -> Contact | None:
        # a step between two poses whose inflated spheres touch no SOLID Max voxel has no contact (the
        # inflation covers it): only steps at poses that do are searched. In a shortest counterexample no
        # pose before the last has a hit for any input, so only the step into the last pose can hold one
        if shortest:
            steps = {len(run) - 1}
        else:
            near = set(poses_touching_solid(stencil, abstraction, np.asarray(run)).tolist())
            steps = {k for k, p in enumerate(run) if p in near or (k > 0 and run[k - 1] in near)}
        segs = np.asarray(graph.segment_names, dtype=object)[graph.segment_of[run]].tolist()
        return body.first_contact(graph.configs[run], stencil.clearance, g.occupancy, g.translate, g.voxel_size,
                                  steps, segs)

    cex.contact = contact_of(poses)
    if cex.contact is not None and cex.contact.step < len(run) - 1:
        cex.poses = run[: cex.contact.step + 1]  # a non-shortest trace: the run ends at its first contact
        cex.values = {x: c[: cex.contact.step + 1] for x, c in cex.values.items()}
    if cex.contact is None:
        # the last pose's inflated sphere also covers half of each step out of it: every run through
        # the pose goes on along one of them, so a contact there is a real contact of a longer run. Only the
        # steps the variables' values allow there (a tree's guards) are runs
        best: tuple[float, int, Contact, dict[str, int]] | None = None
        here = {x: int(c[-1]) for x, c in cex.values.items()}
        for _, q, after in graph.moves(cex.pose, here):
            if q == cex.pose:
                continue
            c = contact_of([cex.pose, q])  # the run before has no contact: only this step is new
            if c is not None and c.step == 1 and (best is None or (c.fraction, q) < best[:2]):
                c.step = len(run)  # as a step of the whole run
                best = (c.fraction, q, c, after)
        if best is not None:
            q, cex.contact = best[1], best[2]
            cex.poses = np.append(run, q)
            cex.values = {x: np.append(c, best[3][x]) for x, c in cex.values.items()}
    return cex


def touching_solid(stencil: Stencil, occ: np.ndarray, poses: Iterable[int]) -> list[int]:
    """The poses among ``poses`` whose inflated spheres touch a SOLID voxel of the Max grid ``occ``."""
    uniq = np.unique(np.fromiter(poses, dtype=np.int64))
    out = []
    chunk = stencil.chunk_poses()
    for a in range(0, len(uniq), chunk):
        p, v = stencil.touched_many(uniq[a:a + chunk])
        out.append(np.unique(p[occ[v[:, 0], v[:, 1], v[:, 2]]]))
    return np.concatenate(out).tolist() if out else []
