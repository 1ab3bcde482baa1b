"""Each guard of the refinement loop, with small fake backends, strategies and encodings.

The loop must never turn a wrong answer from a plugin into a verdict: every guard ends UNKNOWN with
its reason (or a PluginError naming the plugin), and UNSAFE needs an exact contact.
"""

from __future__ import annotations

import textwrap
import time

import numpy as np
import pytest

from voxcegar.core import plugins
from voxcegar.core.encode import BoxesEncoding, Encoding
from voxcegar.core.loop import load_problem, run
from voxcegar.core.model import TRUE
from voxcegar.core.refine import RefinePlan, Refiner
from voxcegar.core.result import CheckResult, Verdict
from workflow import WALL

# a small block in the middle of the Base-2 leaf it makes SOLID; the gripper passes that leaf's face
# 2 cm away, far from the block: the first counterexample is spurious (SAFE at Max 16)
CLEAR = (WALL.replace("[[0.2, 0.2, 0.2], [1.2, 1.2, 1.2]]", "[[0.78, 0.78, 0.2], [0.78, 0.78, 1.4]]")
         .replace("min = [0.85, 0.85, 0.85], max = [1.6, 1.6, 1.6]", "min = [1.25, 1.25, 1.25], max = [1.35, 1.35, 1.35]"))


# beside the small block's Max-16 voxels ([1.2, 1.4] per axis): 5 mm between the sphere and their face,
# less than the 1 cm inflation of 2 cm steps: only motion refinement can show it SAFE
BESIDE = (CLEAR.replace("[[0.78, 0.78, 0.2], [0.78, 0.78, 1.4]]", "[[1.155, 1.3, 0.9], [1.155, 1.3, 1.5]]"))


@pytest.fixture
def beside(tmp_path):
    p = tmp_path / "beside.toml"
    p.write_text(textwrap.dedent(BESIDE))
    return load_problem(p, 16)


@pytest.fixture
def wall(tmp_path):
    p = tmp_path / "wall.toml"
    p.write_text(textwrap.dedent(WALL))
    return load_problem(p, 16)


@pytest.fixture
def clear(tmp_path):
    p = tmp_path / "clear.toml"
    p.write_text(textwrap.dedent(CLEAR))
    return load_problem(p, 16)


def explicit():
    return plugins.get_backend("explicit")()


class AllSolid(Encoding):
    """Lies: every probed voxel is SOLID, whatever the abstraction says."""
    name = "all-solid-test"

    def solid(self, view):  # noqa: ARG002  (signature fixed by Encoding.solid)
        return TRUE


class Fixed(Refiner):
    """Returns the plan it was given, whatever the counterexample."""
    name = "fixed-test"

    def __init__(self, plan):
        self.fixed = plan

    def plan(self, ctx):  # noqa: ARG002  (signature fixed by Refiner.plan)
        return self.fixed


class Raising(Refiner):
    name = "raising-test"

    def plan(self, ctx):  # noqa: ARG002  (signature fixed by Refiner.plan)
        raise ZeroDivisionError("boom in plan")


def test_reference_wall_is_unsafe_with_a_real_contact(wall):
    o = run(wall, explicit(), plugins.get_refiner("single")(), BoxesEncoding(), 2)
    assert o.verdict is Verdict.UNSAFE and o.contact is not None
    lo = wall.grid.translate + np.asarray(o.contact.voxel) * wall.grid.voxel_size
    gap = np.maximum(0, np.maximum(lo - o.contact.position, o.contact.position - (lo + wall.grid.voxel_size)))
    assert np.linalg.norm(gap) <= 0.04 + 1e-9  # the reported centre is really within the radius


def test_a_free_hit_leaf_is_unknown(wall):
    o = run(wall, explicit(), plugins.get_refiner("single")(), AllSolid(), 2)
    assert o.verdict is Verdict.UNKNOWN and "is FREE in the abstraction" in o.reason


def test_a_max_res_hit_the_grid_does_not_confirm_is_unknown(wall):
    o = run(wall, explicit(), plugins.get_refiner("single")(), AllSolid(), 16)
    assert o.verdict is Verdict.UNKNOWN and "FREE" in o.reason
    assert o.counterexample is None


def test_a_strategy_declaring_a_spurious_counterexample_real_is_unknown(clear):
    o = run(clear, explicit(), Fixed(RefinePlan(real=True, why="trust me")), BoxesEncoding(), 2)
    assert o.verdict is Verdict.UNKNOWN
    assert "declared a spurious counterexample real" in o.reason and "trust me" in o.reason


def test_a_plan_naming_a_non_leaf_is_unknown(clear):
    from voxcegar.core.abstraction import Leaf
    o = run(clear, explicit(), Fixed(RefinePlan([Leaf(8, (0, 0, 0))])), BoxesEncoding(), 2)
    assert o.verdict is Verdict.UNKNOWN and "not a leaf" in o.reason


def test_an_empty_plan_is_unknown_naming_the_strategy(clear):
    o = run(clear, explicit(), Fixed(RefinePlan([])), BoxesEncoding(), 2)
    assert o.verdict is Verdict.UNKNOWN
    assert "'fixed-test' returned an empty refinement plan" in o.reason
    assert len(o.iterations) == 1  # not the same check again and again


def test_a_plan_that_is_no_plan_names_the_strategy(clear):
    with pytest.raises(plugins.PluginError, match="Fixed.*failed in plan"):
        run(clear, explicit(), Fixed(None), BoxesEncoding(), 2)


def test_an_exception_inside_a_strategy_names_it(clear):
    with pytest.raises(plugins.PluginError, match="Raising.*failed in plan.*ZeroDivisionError: boom in plan"):
        run(clear, explicit(), Raising(), BoxesEncoding(), 2)


def test_the_timeout_counts_from_the_given_start_and_quotes_the_limit(wall):
    o = run(wall, explicit(), plugins.get_refiner("single")(), BoxesEncoding(), 2, timeout=5.0,
            started=time.perf_counter() - 10.0)
    assert o.verdict is Verdict.UNKNOWN
    assert o.reason.startswith("timeout after 5 s (the limit you gave") and not o.iterations


class SafeLiar:
    """Not a backend class at all: says UNSAFE with a trace that does not replay."""


def test_a_trace_that_does_not_replay_is_unknown(wall):
    from voxcegar.core.backend import Backend
    from voxcegar.core.result import Trace

    class Forger(Backend):
        name = "forger-test"
        capabilities = frozenset({"inputs", "choice"})

        @classmethod
        def availability(cls):
            return True, "test"

        def check(self, model, *, timeout=None, progress=None):  # noqa: ARG002  (signature fixed by Backend.check)
            step = {n: 0 for n in list(model.state) + list(model.inputs)}
            step["pose"] = 3  # the initial pose is 0
            return CheckResult(Verdict.UNSAFE, self.name, trace=Trace([step], "no_collision"))

    o = run(wall, Forger(), plugins.get_refiner("single")(), BoxesEncoding(), 2)
    assert o.verdict is Verdict.UNKNOWN and "does not replay" in o.reason


def test_motion_refinement_is_recorded_and_the_problem_is_not_changed(beside):
    n = beside.graph.n_poses
    o = run(beside, explicit(), plugins.get_refiner("single")(), BoxesEncoding(), 2)
    assert o.verdict is Verdict.SAFE, o.reason
    assert o.motion_refinements > 0
    assert beside.graph.n_poses == n  # the loop works on its own copy
    moves = [m for it in o.iterations for m in it.motion if m["kind"] == "motion"]
    assert len(moves) == o.motion_refinements
    for m in moves:
        assert m["inflation"][1] <= m["inflation"][0]  # only ever finer
        assert m["miss_distance"] >= 0.005 - 1e-9  # never closer than the 5 mm gap
    direct = run(beside, explicit(), plugins.get_refiner("single")(), BoxesEncoding(), 16)
    assert direct.verdict is Verdict.SAFE and direct.motion_refinements == o.motion_refinements


def test_motion_refinement_stops_unknown_below_the_tolerance(beside):
    o = run(beside, explicit(), plugins.get_refiner("single")(), BoxesEncoding(), 16, motion_tolerance=0.011)
    assert o.verdict is Verdict.UNKNOWN and "mm of contact" in o.reason


def _real_trace(problem):
    """A genuine counterexample of the model (from explicit), and the model."""
    from voxcegar.core.abstraction import Abstraction
    from voxcegar.core.encode import AbstractionView, build_model
    model = build_model(problem.graph, problem.stencil, AbstractionView(Abstraction(problem.grid, 16), problem.envelope),
                        BoxesEncoding())
    res = explicit().check(model)
    assert res.verdict is Verdict.UNSAFE
    return model, res.trace


def _forged(trace, t, **values):
    from voxcegar.core.result import Trace
    steps = [dict(s) for s in trace.steps]
    steps[t].update(values)
    return Trace(steps, trace.invariant)


def test_replay_accepts_the_real_trace_and_rejects_forgeries(wall):
    from voxcegar.core.result import TraceError, replay
    model, trace = _real_trace(wall)
    assert replay(model, trace).length == trace.length
    with pytest.raises(TraceError, match="not an initial value"):
        replay(model, _forged(trace, 0, pose=1))                           # a wrong init
    with pytest.raises(TraceError, match="does not follow"):
        replay(model, _forged(trace, 2, pose=trace.steps[2]["pose"] + 5))  # a wrong transition
    with pytest.raises(TraceError, match="outside its domain"):
        replay(model, _forged(trace, 1, ox=model.inputs["ox"].hi + 1))     # an out-of-range input
    with pytest.raises(TraceError, match="holds at every step"):
        replay(model, _forged(trace, trace.length - 1, ox=model.inputs["ox"].lo))  # no violation at the end


def test_an_unsettled_near_miss_does_not_hide_a_later_contact(tmp_path):
    """Below the tolerance the near miss beside the block is left out (never SAFE), and the search goes on:
    the later step into the block is a real contact, so the answer is UNSAFE there."""
    p = tmp_path / "beside_then_in.toml"
    p.write_text(textwrap.dedent(BESIDE).replace("[[1.155, 1.3, 0.9], [1.155, 1.3, 1.5]]",
                                                 "[[1.155, 1.3, 0.9], [1.155, 1.3, 1.5], [1.3, 1.3, 1.3]]"))
    problem = load_problem(p, 16)
    o = run(problem, explicit(), plugins.get_refiner("single")(), BoxesEncoding(), 16, motion_tolerance=0.011)
    assert o.verdict is Verdict.UNSAFE and o.contact is not None
    assert any(m["kind"] == "unresolved" for it in o.iterations for m in it.motion)
    assert o.contact.position[2] > 1.3 and o.contact.position[0] > 1.155  # on the last step, not beside


def test_a_backend_lacking_what_the_model_needs_fails_at_selection(wall):
    from voxcegar.core.backend import Backend

    class NoInputs(Backend):
        name = "no-inputs-test"
        capabilities = frozenset({"proof", "choice"})

        def check(self, model, *, timeout=None, progress=None):  # noqa: ARG002  (signature fixed by Backend.check)
            raise AssertionError("never called")

    with pytest.raises(plugins.PluginError, match="'no-inputs-test' cannot check the collision model: it lacks inputs"):
        run(wall, NoInputs(), plugins.get_refiner("single")(), BoxesEncoding(), 2)
