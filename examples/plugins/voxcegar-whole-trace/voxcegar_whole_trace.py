"""voxcegar plugin: the refinement strategy ``whole-trace``.

It splits, by one level, every SOLID abstract leaf that the gripper touches at *any*
pose of the counterexample trace, not only at the violating one. voxcegar finds this
module through the entry point ``whole-trace = "voxcegar_whole_trace"`` in the group
``voxcegar`` (see pyproject.toml) and calls its ``register_refiners`` hook.
"""

from __future__ import annotations

from voxcegar.core.hookspecs import hookimpl
from voxcegar.core.refine import RefineContext, RefinePlan, Refiner


class WholeTrace(Refiner):
    name = "whole-trace"
    description = "split every SOLID leaf touched anywhere along the counterexample trace, one level each"

    def plan(self, ctx: RefineContext) -> RefinePlan:
        a = ctx.abstraction
        seen: set = set()
        leaves = []
        poses = dict.fromkeys(int(s["pose"]) for s in ctx.counterexample.steps)  # trace order, no repeats
        for pose in poses:
            for leaf in ctx.touched_solid_leaves(pose):
                if leaf.res < a.max_res and leaf not in seen:
                    seen.add(leaf)
                    leaves.append(leaf)
        if not leaves:  # every touched SOLID leaf is a Max-res voxel: nothing left to split
            return RefinePlan(real=True, why="every SOLID voxel touched along the trace is at Max-resolution")
        return RefinePlan(leaves)


@hookimpl
def register_refiners(register):
    register(WholeTrace)
