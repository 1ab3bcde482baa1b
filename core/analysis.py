"""From a backend's trace to a counterexample in world terms, and the Max-res check."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from .abstraction import Abstraction, Leaf
from .geometry import Stencil
from .model import Model, evaluate
from .motion import PoseGraph
from .result import Trace


@dataclass
class Counterexample:
    """A run of the robot ending in a (possibly spurious) collision.

    steps       : per state, {pose, segment, position (metres)}
    probe_voxel : the Max-res voxel the checker probed at the last step
    leaf        : the abstract voxel (leaf) containing it, which the model saw as SOLID
    max_voxels  : touched Max-res voxels that are SOLID at the last pose (empty = spurious)
    """

    steps: list[dict[str, Any]]
    probe_voxel: tuple[int, int, int]
    leaf: Leaf
    leaf_box: tuple[list[float], list[float]]
    max_voxels: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))
    invariant: str = "no_collision"
    sphere: int = 0  # which of the gripper's spheres the probe belonged to

    @property
    def length(self) -> int:
        return len(self.steps)

    @property
    def pose(self) -> int:
        return int(self.steps[-1]["pose"])

    @property
    def real(self) -> bool:
        return len(self.max_voxels) > 0


def analyse(model: Model, trace: Trace, graph: PoseGraph, stencil: Stencil,
            abstraction: Abstraction) -> Counterexample:
    """Read pose and probe from a replayed trace and locate the hit leaf."""
    pose_var = model.meta["pose_var"]
    steps = []
    for s in trace.steps:
        p = int(s[pose_var])
        steps.append({"pose": p, "segment": graph.segment_names[int(graph.segment_of[p])],
                      "position": [round(float(v), 6) for v in graph.positions[p]]})
    env = {n: np.int64(v) for n, v in trace.steps[-1].items()}
    probe = tuple(int(evaluate(model.defines[n], env, model)) for n in model.meta["probe_voxel"])
    leaf = abstraction.leaf_of(probe)  # type: ignore[arg-type]
    cex = Counterexample(steps, probe, leaf, abstraction.box(leaf), invariant=trace.invariant)  # type: ignore[arg-type]
    sph = model.meta.get("sphere_input")
    cex.sphere = int(trace.steps[-1][sph]) if sph else 0
    cex.max_voxels = stencil.colliding_voxels(cex.pose, abstraction.grid.occupancy)
    return cex


def nearest_voxel(cex: Counterexample, graph: PoseGraph, abstraction: Abstraction) -> Optional[tuple[int, int, int]]:
    """Of the real colliding Max voxels, the one whose centre is nearest the sphere centre."""
    if not cex.real:
        return None
    g = abstraction.grid
    centres = g.translate + (cex.max_voxels + 0.5) * g.voxel_size
    d = np.linalg.norm(centres - graph.positions[cex.pose], axis=1)
    return tuple(int(v) for v in cex.max_voxels[int(np.argmin(d))])  # type: ignore[return-value]
