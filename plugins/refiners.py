"""Built-in refinement strategies, registered through the same hook a third party uses."""

from __future__ import annotations

from voxcegar.core.hookspecs import hookimpl
from voxcegar.core.refine import RefineContext, RefinePlan, Refiner


class Single(Refiner):
    name = "single"
    description = "split the one abstract voxel the counterexample hit (the paper's strategy)"

    def plan(self, ctx: RefineContext) -> RefinePlan:
        leaf = ctx.counterexample.leaf
        if leaf.res >= ctx.abstraction.max_res:
            return RefinePlan(real=True, why="the hit voxel is at Max-resolution")
        return RefinePlan([leaf])


class AllAtPose(Refiner):
    name = "all-at-pose"
    description = "split every SOLID leaf the sphere touches at the violating pose, one level each"

    def plan(self, ctx: RefineContext) -> RefinePlan:
        leaves = [l for l in ctx.touched_solid_leaves() if l.res < ctx.abstraction.max_res]
        if not leaves:
            return RefinePlan(real=True, why="every touched SOLID voxel is at Max-resolution")
        return RefinePlan(leaves)


class Deep(Refiner):
    name = "deep"
    description = ("split the hit leaf down through every level where the touched part stays SOLID, "
                   "straight to where free space appears; SOLID to Max-res means the hit is real")

    def plan(self, ctx: RefineContext) -> RefinePlan:
        return _deep(ctx, [ctx.counterexample.leaf])


class DeepAllAtPose(Refiner):
    name = "deep-all"
    description = "all-at-pose and deep combined: every touched SOLID leaf, each split deep"

    def plan(self, ctx: RefineContext) -> RefinePlan:
        return _deep(ctx, ctx.touched_solid_leaves())


def _deep(ctx: RefineContext, start: list) -> RefinePlan:
    """Split each start leaf, then every SOLID child that still holds a touched voxel,
    down to where the touched part is FREE: the next check cannot fail on it again.
    A touched voxel SOLID at Max-res inside a start leaf means the hit is real."""
    a = ctx.abstraction
    touched = ctx.touched_voxels()
    solid_max = a.pyramid[a.max_res][touched[:, 0], touched[:, 1], touched[:, 2]]
    plan = []
    for leaf in start:
        s = a.max_res // leaf.res
        inside = (touched // s == leaf.index).all(axis=1)
        if (inside & solid_max).any():
            return RefinePlan(real=True, why=f"leaf {leaf.res}:{leaf.index} holds a touched voxel SOLID at Max-resolution")
        frontier = [leaf] if leaf.res < a.max_res else []
        while frontier:
            l = frontier.pop()
            plan.append(l)
            for child in a.children(l):
                cs = a.max_res // child.res
                if (child.res < a.max_res and a.pyramid[child.res][child.index]
                        and (touched // cs == child.index).all(axis=1).any()):
                    frontier.append(child)
    if not plan:
        return RefinePlan(real=True, why="every touched SOLID voxel is at Max-resolution")
    return RefinePlan(plan)


@hookimpl
def register_refiners(register):
    for cls in (Single, AllAtPose, Deep, DeepAllAtPose):
        register(cls)
