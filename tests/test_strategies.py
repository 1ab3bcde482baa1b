"""The refinement strategies beyond the paper's `single`: same answers, fewer checker runs."""

import textwrap

import numpy as np
import pytest

from conftest import EXAMPLES
from voxcegar.core import plugins
from voxcegar.core.refine import RefineContext, RefinePlan, Refiner
from voxcegar.core.result import Verdict
from workflow import WALL, problem_for, verify

COLLISION = EXAMPLES / "pick_and_place" / "collision.toml"
NEAR = EXAMPLES / "pick_and_place" / "near_miss.toml"
STRATEGIES = ["single", "all-at-pose", "deep", "deep-all"]
BASES = [2, 4, 8]


@pytest.fixture(scope="module")
def at_128():
    """(base, strategy) -> Outcome on collision.toml at Max 128, explicit backend."""
    return {(b, s): verify(COLLISION, base=b, max_res=128, refine=s) for b in BASES for s in STRATEGIES}


def test_all_builtins_are_registered():
    assert set(STRATEGIES) <= set(plugins.refiners())


@pytest.mark.slow  # the at_128 fixture: 12 runs at Max 128, about 20 s
@pytest.mark.parametrize("base", BASES)
@pytest.mark.parametrize("strategy", ["all-at-pose", "deep", "deep-all"])
def test_same_counterexample_as_single(at_128, base, strategy):
    ref, o = at_128[(base, "single")], at_128[(base, strategy)]
    assert ref.verdict is Verdict.UNSAFE and o.verdict is Verdict.UNSAFE, o.reason
    assert o.counterexample.length == ref.counterexample.length
    assert o.counterexample.pose == ref.counterexample.pose
    assert [s["pose"] for s in o.counterexample.steps] == [s["pose"] for s in ref.counterexample.steps]
    assert o.real_voxel == ref.real_voxel


@pytest.mark.slow  # the at_128 fixture: 12 runs at Max 128, about 20 s
@pytest.mark.parametrize("base", BASES)
@pytest.mark.parametrize("strategy", ["all-at-pose", "deep", "deep-all"])
def test_at_least_30_percent_fewer_checker_runs(at_128, base, strategy):
    single, o = len(at_128[(base, "single")].iterations), len(at_128[(base, strategy)].iterations)
    assert o <= 0.7 * single, f"{strategy} at base {base}: {o} checker runs against {single} for single"


class Recording(Refiner):
    """Wraps a strategy and keeps what it saw and planned, for checking post-conditions."""

    name = "recording"

    def __init__(self, inner: str):
        self.inner = plugins.get_refiner(inner)()
        self.seen: list[tuple[np.ndarray, list, object, RefinePlan]] = []

    def plan(self, ctx: RefineContext) -> RefinePlan:
        plan = self.inner.plan(ctx)
        self.seen.append((ctx.touched_voxels().copy(), ctx.touched_solid_leaves(), ctx.counterexample.leaf, plan))
        return plan


def test_all_at_pose_splits_every_touched_solid_leaf_one_level():
    rec = Recording("all-at-pose")
    o = verify(COLLISION, base=4, max_res=128, refiner_obj=rec)
    assert o.verdict is Verdict.UNSAFE
    assert any(len(plan.leaves) > 1 for *_, plan in rec.seen), "some pose touches several SOLID leaves"
    for _touched, solid, hit, plan in rec.seen:
        assert plan.leaves == [l for l in solid if l.res < 128]
        assert hit in plan.leaves
    for it, (*_, plan) in zip(o.iterations, rec.seen, strict=False):
        assert len(it.refined) == len(plan.leaves)


def test_deep_frees_the_touched_part_of_the_hit_leaf():
    """After a deep plan the pose can never fail again inside the hit leaf (FREE stays FREE)."""
    rec = Recording("deep")
    o = verify(COLLISION, base=2, max_res=128, refiner_obj=rec)
    a = o.abstraction
    assert any(len(plan.leaves) > 1 for *_, plan in rec.seen), "some hit leaf needed several levels"
    for touched, _solid, hit, plan in rec.seen:
        assert plan.leaves[0] == hit and not plan.real
        inside = touched[(touched // (128 // hit.res) == hit.index).all(axis=1)]
        assert len(inside) and not a.leaf_values_at(inside).any()
    # a pose that failed once never failed again at a leaf inside an earlier hit leaf
    hits = [(it.pose, tuple(it.hit["index"]), it.hit["resolution"]) for it in o.iterations]
    for i, (p, idx, r) in enumerate(hits):
        for q, idx2, r2 in hits[i + 1:]:
            if q == p and r2 >= r:
                assert tuple(v // (r2 // r) for v in idx2) != idx


@pytest.mark.slow  # four runs at Max 128 on near_miss, about 30 s
def test_near_miss_stays_safe_with_every_strategy():
    ref = verify(NEAR, base=4, max_res=128)
    for s in STRATEGIES[1:]:
        o = verify(NEAR, base=4, max_res=128, refine=s)
        assert o.verdict is Verdict.SAFE and o.proof == "complete", (s, o.reason)
        assert len(o.iterations) <= len(ref.iterations)


@pytest.fixture
def wall(tmp_path):
    p = tmp_path / "wall.toml"
    p.write_text(textwrap.dedent(WALL))
    return p


@pytest.mark.parametrize("strategy", ["deep", "deep-all"])
def test_deep_ends_unsafe_without_another_run_when_solid_to_max(wall, strategy):
    """--paper-mode (no Max-res check): single refines the hit voxel down to Max and checks again;
    deep sees that the touched voxel in the hit leaf is SOLID at Max-res and stops at once."""
    single = verify(wall, base=2, max_res=16, paper_mode=True)
    o = verify(wall, base=2, max_res=16, refine=strategy, paper_mode=True)
    assert single.verdict is Verdict.UNSAFE and o.verdict is Verdict.UNSAFE, o.reason
    assert single.counterexample.leaf.res == 16
    last = o.iterations[-1]
    assert last.verdict == "unsafe" and last.refined == []
    assert o.counterexample.leaf.res < 16  # the run stopped above Max-res ...
    assert o.abstraction.solid_to_max(o.counterexample.leaf)  # ... on a leaf SOLID all the way down
    assert o.counterexample.real
    assert len(o.iterations) < len(single.iterations)
    assert (o.counterexample.length, o.counterexample.pose) == (single.counterexample.length,
                                                                 single.counterexample.pose)
    assert o.real_voxel == single.real_voxel


def test_deep_declares_real_only_when_a_touched_voxel_is_solid_at_max(wall):
    """The plan-level contract, directly: spurious -> leaves to split; real -> real=True."""
    o = verify(wall, base=2, max_res=16, refine="deep", paper_mode=True)
    a, cex = o.abstraction, o.counterexample
    ctx = RefineContext(a, cex, problem_for(wall, 16).stencil)
    plan = plugins.get_refiner("deep")().plan(ctx)
    assert plan.real and "SOLID at Max" in plan.why
    assert plugins.get_refiner("single")().plan(ctx).leaves == [cex.leaf]
