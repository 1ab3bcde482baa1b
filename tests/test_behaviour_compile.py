"""The behaviour-tree compiler on small trees whose graphs are worked out by hand from docs/behaviour.md.

Targets lie on axes at multiples of the 1 cm step, so every sampled pose is known exactly; each expected
graph below is the hand execution of the tree, tick by tick, not the compiler's output copied.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import require_backend
from voxcegar.core.behaviour.compile import CompiledBehaviour, compile_behaviour
from voxcegar.core.behaviour.spec import BehaviourSpec, MotionType
from voxcegar.core.behaviour.tick import Ticker
from voxcegar.core.behaviour.tree import BehaviourError, BtNode
from voxcegar.core.motion import sample_polyline

TARGETS = {"home": [0.0, 0.0, 0.0], "A": [0.03, 0.0, 0.0], "B": [0.03, 0.02, 0.0], "C": [0.0, 0.02, 0.0]}


def N(kind: str, *children: BtNode, name: str | None = None, line: int = 1, **attrs: str) -> BtNode:
    return BtNode(kind, name or kind, dict(attrs), list(children), "", "task.xml", line)


def paths(root: BtNode, prefix: str = "Main") -> BtNode:
    """Give every node its ``Main/...`` path (what the front end does)."""
    root.path = f"{prefix}/{root.name}"
    for c in root.children:
        paths(c, root.path)
    return root


def spec(tree: BtNode, outcomes: dict[str, str] | None = None, **kw) -> BehaviourSpec:
    return BehaviourSpec(paths(tree), {"MoveL": MotionType("target", "linear")}, outcomes or {},
                         {k: np.array(v) for k, v in TARGETS.items()}, kw.pop("start", "home"), 0.01, **kw)


def executions(cb: CompiledBehaviour, k: int) -> set[tuple]:
    """Every execution of at most k ticks: ((events, position) per tick), ending at a finished state or k.
    The states are the compiled behaviour's: a pose and the blackboard's variables."""
    g = cb.graph
    out: set[tuple] = set()

    def go(state: tuple, run: tuple) -> None:
        u = state[0]
        if u in cb.finished or len(run) == k:
            out.add(run + ((cb.finished.get(u, "..."),),))
            return
        for v, nxt in cb.graph.next_states(state):
            ev = tuple((e["node"], e["status"]) for e in cb.ticks[(u, v)])
            go(nxt, run + ((ev, tuple(round(float(x), 9) for x in g.positions[v])),))

    go(cb.graph.first_state(), ())
    return out


def xs(*values: float) -> list[list[float]]:
    return [[v, 0.0, 0.0] for v in values]


def test_a_sequence_of_two_moves_is_a_chain_of_its_poses_and_ticks():
    cb = compile_behaviour(spec(N("Sequence", N("MoveL", name="a", target="A"), N("MoveL", name="b", target="B"))))
    g = cb.graph
    # home -> A in 3 steps (the tick reaching A is RUNNING), then A SUCCESS and B's first step in one tick
    want = xs(0, 0.01, 0.02, 0.03) + [[0.03, 0.01, 0], [0.03, 0.02, 0], [0.03, 0.02, 0]]
    assert np.allclose(g.positions, want, atol=1e-12)
    assert g.successors == [(1,), (2,), (3,), (4,), (5,), (6,), (6,)]
    a, b = "Main/Sequence/a", "Main/Sequence/b"
    assert cb.ticks[(0, 1)] == cb.ticks[(1, 2)] == cb.ticks[(2, 3)] == [{"node": a, "status": "RUNNING"}]
    assert cb.ticks[(3, 4)] == [{"node": a, "status": "SUCCESS"}, {"node": b, "status": "RUNNING"}]
    assert cb.ticks[(5, 6)] == [{"node": b, "status": "SUCCESS"}]
    assert cb.finished == {6: "SUCCESS"} and cb.ticks[(6, 6)] == []
    assert [g.segment_names[s] for s in g.segment_of] == (
        ["start"] + ["Main/Sequence/a(target=A)"] * 3 + ["Main/Sequence/b(target=B)"] * 3)
    # behaviour_of skips ids added later by motion refinement and names where the robot was
    assert cb.behaviour_of([2, 3, 99, 4]) == [{"node": a, "status": "RUNNING", "pose": 2},
                                              {"node": a, "status": "SUCCESS", "pose": 3},
                                              {"node": b, "status": "RUNNING", "pose": 3}]


def test_a_fallback_over_an_any_condition_reaches_both_branches():
    tree = N("Fallback", N("IsNear"), N("MoveL", target="A"))
    cb = compile_behaviour(spec(tree, {"IsNear": "any"}))
    near, move = "Main/Fallback/IsNear", "Main/Fallback/MoveL"
    p0, p1, p2, p3 = ((0.0, 0.0, 0.0), (0.01, 0.0, 0.0), (0.02, 0.0, 0.0), (0.03, 0.0, 0.0))
    assert executions(cb, 10) == {
        ((((near, "SUCCESS"),), p0), ("SUCCESS",)),
        ((((near, "FAILURE"), (move, "RUNNING")), p1), (((move, "RUNNING"),), p2), (((move, "RUNNING"),), p3),
         (((move, "SUCCESS"),), p3), ("SUCCESS",)),
    }
    assert cb.n_states == 6   # start, done at home, three poses on the way, done at A


def test_a_reactive_sequence_halts_the_motion_and_the_next_starts_where_the_robot_stopped():
    tree = N("Fallback", N("ReactiveSequence", N("IsClear"), N("MoveL", name="toA", target="A")),
             N("MoveL", name="toC", target="C"))
    cb = compile_behaviour(spec(tree, {"IsClear": "any"}))
    g = cb.graph
    clear, to_a, to_c = "Main/Fallback/ReactiveSequence/IsClear", "Main/Fallback/ReactiveSequence/toA", \
        "Main/Fallback/toC"
    # halted at (0.01, 0, 0): the path to C = (0, 0.02, 0) is 0.02236 m long, so 3 equal steps from there
    here, c = np.array([0.01, 0.0, 0.0]), np.array([0.0, 0.02, 0.0])
    u = next(i for i in range(cb.n_states) if np.allclose(g.positions[i], here) and i not in cb.finished
             and any(e["node"] == to_a for t in cb.ticks if t[1] == i for e in cb.ticks[t]))
    first = here + (c - here) / 3
    v = next(v for v in g.successors[u] if np.allclose(g.positions[v], first, atol=1e-12))
    assert cb.ticks[(u, v)] == [{"node": clear, "status": "FAILURE"}, {"node": to_c, "status": "RUNNING"}]
    w = g.successors[v][0]
    assert np.allclose(g.positions[w], here + 2 * (c - here) / 3, atol=1e-12)
    # every interrupted start (home, 1 cm, 2 cm, at A) gets its own path to C: 1 + 3 + 3 + 3 distinct poses
    # besides A's line, and the direct path from home
    starts = {tuple(np.round(g.positions[i], 9)) for i in range(cb.n_states)}
    for x in (0.0, 0.01, 0.02, 0.03):
        h = np.array([x, 0.0, 0.0])
        n = int(np.ceil(np.linalg.norm(c - h) / 0.01 - 1e-9))
        for j in range(1, n + 1):
            assert tuple(np.round(h + j * (c - h) / n, 9)) in starts


def test_repeat_counts_its_cycles_one_tick_each():
    cb = compile_behaviour(spec(N("Repeat", N("AlwaysSuccess"), num_cycles="3")))
    ok = (("Main/Repeat/AlwaysSuccess", "SUCCESS"),)
    origin = (0.0, 0.0, 0.0)
    # the wake-up signal ends the tick after each instantaneous cycle: three ticks, then SUCCESS
    assert executions(cb, 10) == {((ok, origin), (ok, origin), (ok, origin), ("SUCCESS",))}
    forever = compile_behaviour(spec(N("Repeat", N("AlwaysSuccess"), num_cycles="-1")))
    # the start (all IDLE), then Repeat RUNNING forever: no count is kept, so one state loops
    assert forever.graph.successors == [(1,), (1,)] and not forever.finished


def test_repeat_around_a_motion_moves_it_the_given_number_of_times():
    tree = N("Repeat", N("Sequence", N("MoveL", name="out", target="A"), N("MoveL", name="back", target="home")),
             num_cycles="2")
    cb = compile_behaviour(spec(tree))
    (run,) = executions(cb, 40)
    xs_run = [round(step[1][0], 9) for step in run[:-1]]
    # out 1, 2, 3; back 2, 1, 0; then again (the tick of back's SUCCESS starts the next cycle's first step)
    assert xs_run == [0.01, 0.02, 0.03, 0.02, 0.01, 0.0, 0.01, 0.02, 0.03, 0.02, 0.01, 0.0, 0.0]
    assert run[-1] == ("SUCCESS",)


def test_a_timeout_may_fire_at_every_later_tick_and_halts_the_motion():
    cb = compile_behaviour(spec(N("Timeout", N("MoveL", target="A"), msec="100")))
    move = (("Main/Timeout/MoveL", "RUNNING"),)
    ends = {(run[-2][1], run[-1][0]) for run in executions(cb, 10)}
    # never in the first tick; then FAILURE wherever the robot is, or the motion ends with SUCCESS at A
    assert ends == {((0.01, 0.0, 0.0), "FAILURE"), ((0.02, 0.0, 0.0), "FAILURE"), ((0.03, 0.0, 0.0), "FAILURE"),
                    ((0.03, 0.0, 0.0), "SUCCESS")}
    fired = [run for run in executions(cb, 10) if len(run) == 3]
    assert fired == [((move, (0.01, 0.0, 0.0)), ((), (0.01, 0.0, 0.0)), ("FAILURE",))]


def test_two_motions_at_once_under_a_parallel_is_an_error_naming_the_line():
    tree = N("Parallel", N("MoveL", name="a", target="A", line=7), N("MoveL", name="b", target="C", line=8))
    with pytest.raises(BehaviourError, match=r"task\.xml:8: .*Main/Parallel/b.*Main/Parallel/a"):
        compile_behaviour(spec(tree))


def test_unknown_nodes_missing_targets_and_unset_entries_are_errors():
    with pytest.raises(BehaviourError, match=r"task\.xml:4: Frobnicate .*unknown node type"):
        compile_behaviour(spec(N("Sequence", N("Frobnicate", line=4))))
    with pytest.raises(BehaviourError, match=r"task\.xml:1: .*target='nowhere' names no target"):
        compile_behaviour(spec(N("MoveL", target="nowhere")))
    with pytest.raises(BehaviourError, match=r"task\.xml:1: .*'g' is read before it is set"):
        compile_behaviour(spec(N("MoveL", target="{g}")))
    with pytest.raises(BehaviourError, match="more than 3 reachable states"):
        compile_behaviour(spec(N("MoveL", target="A")), max_states=3)


def test_two_ticks_into_one_state_keep_their_own_events():
    tree = N("Sequence", N("Fallback", N("C1"), N("C2")), N("MoveL", target="A"))
    cb = compile_behaviour(spec(tree, {"C1": "any", "C2": "any"}))
    c1, c2, mv = "Main/Sequence/Fallback/C1", "Main/Sequence/Fallback/C2", "Main/Sequence/MoveL"
    first = {tuple((e["node"], e["status"]) for e in cb.ticks[(0, v)]) for v in cb.graph.successors[0]}
    assert first == {((c1, "SUCCESS"), (mv, "RUNNING")), ((c1, "FAILURE"), (c2, "SUCCESS"), (mv, "RUNNING")),
                     ((c1, "FAILURE"), (c2, "FAILURE"))}
    assert len(executions(cb, 10)) == 3


def test_a_blackboard_target_and_a_protective_stop():
    tree = N("Sequence", N("Script", code="g := 'A'"), N("MoveL", target="{g}"))
    cb = compile_behaviour(spec(tree, motion_failure="anywhere"))
    ends = sorted((run[-2][1][0], run[-1][0], len(run)) for run in executions(cb, 10))
    # the first tick may already stop (FAILURE at home), or any later one before A; SUCCESS at A
    assert ends == [(0.0, "FAILURE", 2), (0.01, "FAILURE", 3), (0.02, "FAILURE", 4), (0.03, "SUCCESS", 5)]


def test_subtree_literal_ports_are_in_the_initial_blackboard():
    # a SubTree's _init (its literal ports) is written once, as BehaviorTree.CPP sets them when the tree is created
    sub = N("SubTree", N("MoveL", target="{Sub.goal}"), name="Sub", _init="Sub.goal := 'C'")
    assert Ticker(spec(sub)).initial_bb() == {"Sub.goal": "C"}
    cb = compile_behaviour(spec(sub))
    (run,) = executions(cb, 10)
    assert [step[1] for step in run[:-1]] == [(0.0, 0.01, 0.0), (0.0, 0.02, 0.0), (0.0, 0.02, 0.0)]


def _problem(cb: CompiledBehaviour):
    """A 1 m cell at Max 16 with one SOLID block x, y, z in [0.625, 0.75]x[0.4375, 0.5625]^2 and a 2 cm sphere."""
    from voxcegar.core.body import SphereBody
    from voxcegar.core.geometry import Stencil
    from voxcegar.core.grid import VoxelGrid
    from voxcegar.core.loop import Problem
    occ = np.zeros((16, 16, 16), dtype=bool)
    occ[10:12, 7:9, 7:9] = True
    grid = VoxelGrid(occ, np.zeros(3), 1.0)
    g = cb.graph
    body = SphereBody([((0.0, 0.0, 0.0), 0.02)])
    infl = body.inflation(g.configs, g.edges(), g.n_poses)
    st = Stencil.from_centres(body.centres(g.configs), body.radii, infl, grid.translate, grid.voxel_size,
                              grid.resolution, 0.0)
    return Problem("bt", grid, g, st, st.envelope(occupancy=occ), body)


@pytest.mark.parametrize("wait, verdict", [("wall", "UNSAFE"), ("aside", "SAFE")])
def test_the_loop_finds_the_collision_only_on_the_recovery_branch(wait, verdict):
    from voxcegar.core import plugins
    from voxcegar.core.loop import run
    targets = {"home": np.array([0.2, 0.5, 0.5]), "wall": np.array([0.8, 0.5, 0.5]),
               "aside": np.array([0.4, 0.5, 0.5])}
    # IsClear succeeding ends the run at home; failing moves to the wait target: through the block or short of it
    tree = paths(N("Fallback", N("IsClear"), N("MoveL", name="wait", target=wait)))
    s = BehaviourSpec(tree, {"MoveL": MotionType("target", "linear")}, {"IsClear": "any"}, targets, "home", 0.05)
    cb = compile_behaviour(s)
    cls = plugins.get_backend("explicit")
    out = run(_problem(cb), cls(), plugins.get_refiner("single")(), plugins.get_encoding(cls.preferred_encoding)(),
              4)
    assert out.verdict.value == verdict.lower()
    if verdict == "UNSAFE":
        events = cb.behaviour_of([st["pose"] for st in out.counterexample.steps])
        assert events[0] == {"node": "Main/Fallback/IsClear", "status": "FAILURE", "pose": 0}
        assert {e["node"] for e in events} == {"Main/Fallback/IsClear", "Main/Fallback/wait"}
        # the block's face is at x = 0.625 (voxel 10 of 16): the 2 cm sphere's centre touches it at x = 0.605
        assert out.contact.position == pytest.approx([0.605, 0.5, 0.5], abs=1e-6)


def test_a_finished_stateful_condition_re_ticked_returns_its_status_again():
    # WhileDoElse re-ticks its condition every tick; a Sleep that finished is not reset while the body runs,
    # so StatefulActionNode::tick returns SUCCESS again (no new timer) until the WhileDoElse resets it
    tree = N("WhileDoElse", N("Sleep", msec="10"), N("MoveL", target="A"))
    cb = compile_behaviour(spec(tree))
    sleep, move = "Main/WhileDoElse/Sleep", "Main/WhileDoElse/MoveL"
    runs = executions(cb, 10)
    # the Sleep may wait any number of ticks before it expires; after that it stays SUCCESS
    waits = {sum(1 for t in run[:-1] if t[0] == ((sleep, "RUNNING"),)) for run in runs}
    assert waits == set(range(1, 11))   # 10: still waiting when the bound cuts the run
    done = [run for run in runs if run[-1] == ("SUCCESS",)]
    assert {run[-5:] for run in done} == {(
        (((sleep, "SUCCESS"), (move, "RUNNING")), (0.01, 0.0, 0.0)),
        (((sleep, "SUCCESS"), (move, "RUNNING")), (0.02, 0.0, 0.0)),
        (((sleep, "SUCCESS"), (move, "RUNNING")), (0.03, 0.0, 0.0)),
        (((sleep, "SUCCESS"), (move, "SUCCESS")), (0.03, 0.0, 0.0)),
        ("SUCCESS",))}


O = (0.0, 0.0, 0.0)


def test_sequence_with_memory_ends_the_tick_after_an_instant_child_and_keeps_its_place():
    seq = compile_behaviour(spec(N("Sequence", N("AlwaysSuccess"), N("C")), {"C": "any"}))
    mem = compile_behaviour(spec(N("SequenceWithMemory", N("AlwaysSuccess"), N("C")), {"C": "any"}))
    a, c = ("Main/Sequence/AlwaysSuccess", "Main/Sequence/C")
    assert executions(seq, 5) == {((((a, "SUCCESS"), (c, "SUCCESS")), O), ("SUCCESS",)),
                                  ((((a, "SUCCESS"), (c, "FAILURE")), O), ("FAILURE",))}
    a, c = ("Main/SequenceWithMemory/AlwaysSuccess", "Main/SequenceWithMemory/C")
    # the wake-up signal: AlwaysSuccess's tick returns RUNNING, C runs in the next tick
    assert executions(mem, 5) == {((((a, "SUCCESS"),), O), (((c, "SUCCESS"),), O), ("SUCCESS",)),
                                  ((((a, "SUCCESS"),), O), (((c, "FAILURE"),), O), ("FAILURE",))}


def test_a_parallel_may_halt_the_motion_it_moved_in_the_same_tick():
    tree = N("Parallel", N("MoveL", target="A"), N("C"), success_count="1", failure_count="1")
    cb = compile_behaviour(spec(tree, {"C": "any"}))
    m, c = "Main/Parallel/MoveL", "Main/Parallel/C"
    p1 = (0.01, 0.0, 0.0)
    assert executions(cb, 5) == {((((m, "RUNNING"), (c, "SUCCESS")), p1), ("SUCCESS",)),
                                 ((((m, "RUNNING"), (c, "FAILURE")), p1), ("FAILURE",))}


def test_a_switch_follows_the_blackboard():
    tree = N("Sequence", N("Script", code="x := 2"),
             N("Switch2", N("MoveL", name="one", target="A"), N("MoveL", name="two", target="C"), N("AlwaysFailure"),
               variable="{x}", case_1="1", case_2="2"))
    (run,) = executions(compile_behaviour(spec(tree)), 10)
    assert [t[1] for t in run[:-1]] == [(0.0, 0.01, 0.0), (0.0, 0.02, 0.0), (0.0, 0.02, 0.0)]
    assert run[0][0] == (("Main/Sequence/Script", "SUCCESS"), ("Main/Sequence/Switch2/two", "RUNNING"))


def test_a_while_condition_turning_false_halts_the_motion_where_it_is():
    tree = N("Sequence", N("Script", code="x := 1"),
             N("ReactiveSequence", N("Fallback", N("C"), N("Script", code="x := 0")),
               N("MoveL", target="A", _while="x == 1")))
    cb = compile_behaviour(spec(tree, {"C": "any"}))
    base = "Main/Sequence/ReactiveSequence/"
    stop = ((base + "Fallback/C", "FAILURE"), (base + "Fallback/Script", "SUCCESS"), (base + "MoveL", "SKIPPED"))
    ends = {(run[-2][1], run[-2][0][-3:] == stop, run[-1][0]) for run in executions(cb, 10)}
    # C failing sets x to 0: the running motion is halted (SKIPPED) and the sequence succeeds where the robot is
    assert ends == {(O, True, "SUCCESS"), ((0.01, 0.0, 0.0), True, "SUCCESS"), ((0.02, 0.0, 0.0), True, "SUCCESS"),
                    ((0.03, 0.0, 0.0), True, "SUCCESS"), ((0.03, 0.0, 0.0), False, "SUCCESS")}


def test_run_once_returns_its_first_status_without_ticking_again():
    tree = N("Repeat", N("RunOnce", N("C"), then_skip="false"), num_cycles="2")
    c = "Main/Repeat/RunOnce/C"
    assert executions(compile_behaviour(spec(tree, {"C": "any"})), 5) == {
        ((((c, "SUCCESS"),), O), ((), O), ("SUCCESS",)), ((((c, "FAILURE"),), O), ("FAILURE",))}


def test_a_delay_never_expires_in_its_first_tick():
    cb = compile_behaviour(spec(N("Delay", N("AlwaysSuccess"), delay_msec="100")))
    ok = ((("Main/Delay/AlwaysSuccess", "SUCCESS"),), O)
    wait = ((), O)
    assert executions(cb, 4) == {(wait, ok, ("SUCCESS",)), (wait, wait, ok, ("SUCCESS",)),
                                 (wait, wait, wait, ok, ("SUCCESS",)), (wait, wait, wait, wait, ("...",))}


def test_post_conditions_write_the_blackboard():
    tree = N("Sequence", N("ForceSuccess", N("C", _onSuccess="x := 5", _onFailure="x := 6")),
             N("ScriptCondition", code="x == 5"))
    c, sc = "Main/Sequence/ForceSuccess/C", "Main/Sequence/ScriptCondition"
    assert executions(compile_behaviour(spec(tree, {"C": "any"})), 5) == {
        ((((c, "SUCCESS"), (sc, "SUCCESS")), O), ("SUCCESS",)),
        ((((c, "FAILURE"), (sc, "FAILURE")), O), ("FAILURE",))}


def test_an_arm_moves_in_joint_space_and_reports_tool_points():
    def point(q):   # a planar two-link arm of unit links: joints (n, 2) -> tool points (n, 3)
        q = np.atleast_2d(q)
        x = np.cos(q[:, 0]) + np.cos(q[:, 0] + q[:, 1])
        y = np.sin(q[:, 0]) + np.sin(q[:, 0] + q[:, 1])
        return np.stack([x, y, np.zeros(len(q))], axis=1)

    s = BehaviourSpec(paths(N("MoveJ", target="up")), {"MoveJ": MotionType("target", "joint")}, {},
                      {"zero": np.array([0.0, 0.0]), "up": np.array([0.03, 0.0])}, "zero", 0.01,
                      sample=lambda w: sample_polyline(w, 0.01), point=point)
    cb = compile_behaviour(s)
    g = cb.graph
    assert np.allclose(g.joints, [[0, 0], [0.01, 0], [0.02, 0], [0.03, 0], [0.03, 0]], atol=1e-12)
    assert np.allclose(g.positions, point(g.joints))


def test_minimizing_merges_states_with_one_future_and_keeps_every_execution():
    # a 2-child IfThenElse whose condition fails keeps that FAILURE status (BT.CPP does not reset it), so the
    # motion after it runs in two product states per pose that differ only there: 1 + 2 * 3 + 1 raw states
    tree = N("Fallback", N("IfThenElse", N("C"), N("AlwaysFailure")), N("MoveL", target="A"))
    raw = compile_behaviour(spec(tree, {"C": "any"}))
    small = compile_behaviour(spec(tree, {"C": "any"}), minimize=True)
    assert raw.n_states == 8
    # merged: start, 3 poses, done; the two first ticks into the merged first pose keep their events (one alias)
    assert small.n_states == 6
    assert executions(small, 10) == executions(raw, 10)
    assert len(executions(raw, 10)) == 2


XML = """<?xml version="1.0"?>
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Fallback>
      <{guard} name="guarded">
        <IsClear/>
        <MoveL name="go" target="far"/>
      </{guard}>
      <MoveL name="retreat" target="rest"/>
    </Fallback>
  </BehaviorTree>
</root>
"""

CELL = """
[environment]
boxes = [{{min = [0.47, 0.68, 0.45], max = [0.53, 0.72, 0.55], name = "post"}}]
bounds = {{min = [0.0, 0.0, 0.0], size = 1.0}}
resolution = 64
[robot]
radius = 0.02
[motion]
step = 0.05
[behaviour]
tree = "task.xml"
start = "home"
[behaviour.motions]
MoveL = {{ port = "target", path = "linear" }}
[behaviour.outcomes]
IsClear = "any"
[targets]
home = [0.2, 0.5, 0.5]
far = [0.8, 0.5, 0.5]
rest = [0.5, 0.9, 0.5]
"""


@pytest.mark.parametrize("backend", ["explicit", "nusmv"])
@pytest.mark.parametrize("guard, verdict", [("Sequence", "safe"), ("ReactiveSequence", "unsafe")])
def test_through_the_scenario_only_an_interrupted_motion_retreats_into_the_post(tmp_path, guard, verdict, backend):
    # the retreat to rest = (0.5, 0.9) from (x0, 0.5) crosses y = 0.7 at x = (x0 + 0.5) / 2: from home (0.2) or
    # far (0.8) it passes 0.108 m from the post's corner, from a stop near x0 = 0.5 it goes through the post.
    # A Sequence checks IsClear once (the retreat starts at home); a ReactiveSequence every tick (from any pose).
    from voxcegar.core import plugins
    from voxcegar.core.loop import load_problem, run
    (tmp_path / "task.xml").write_text(XML.format(guard=guard))
    (tmp_path / "cell.toml").write_text(CELL.format())
    problem = load_problem(tmp_path / "cell.toml", None)
    cls = require_backend(backend)
    out = run(problem, cls(), plugins.get_refiner("single")(), plugins.get_encoding(cls.preferred_encoding)(), 4)
    assert out.verdict.value == verdict
    if verdict == "unsafe":
        assert problem.behaviour is not None
        ev = problem.behaviour.behaviour_of([s["pose"] for s in out.counterexample.steps])
        stop = next(e for e in ev if e["status"] == "FAILURE")
        assert stop["node"] == "Main/Fallback/guarded/IsClear"
        x0 = float(problem.graph.positions[stop["pose"]][0])
        assert 0.4 - 1e-9 <= x0 <= 0.6 + 1e-9   # the motion was stopped near the middle
        assert ev[-1]["node"] == "Main/Fallback/retreat"
        # the post's SOLID voxels start at y = 43 / 64 = 0.671875 (a voxel meeting the box is SOLID): the 2 cm
        # sphere's centre touches them no earlier than 0.651875
        assert 0.651875 - 1e-6 <= out.contact.position[1] <= 0.6875


def test_a_halted_sequence_with_memory_resumes_at_the_child_it_was_running():
    # BT.CPP's SequenceWithMemory::halt() is ControlNode::halt() only (commit f3a6c429): the index survives.
    # IsClear fails while MoveL b runs: the retry starts again in the same tick (the ReactiveSequence was RUNNING,
    # no wake-up), IsClear succeeds, and b restarts from where the robot stopped, not a
    tree = N("RetryUntilSuccessful", N("ReactiveSequence", N("IsClear"),
                                       N("SequenceWithMemory", N("MoveL", name="a", target="A"),
                                         N("MoveL", name="b", target="B"))), num_attempts="2")
    cb = compile_behaviour(spec(tree, {"IsClear": "any"}))
    r = "Main/RetryUntilSuccessful/ReactiveSequence"
    ok, bad, a, b = (f"{r}/IsClear", "SUCCESS"), (f"{r}/IsClear", "FAILURE"), f"{r}/SequenceWithMemory/a", \
        f"{r}/SequenceWithMemory/b"
    want = ((((ok, (a, "RUNNING")), (0.01, 0.0, 0.0)), ((ok, (a, "RUNNING")), (0.02, 0.0, 0.0)),
             ((ok, (a, "RUNNING")), (0.03, 0.0, 0.0)), ((ok, (a, "SUCCESS"), (b, "RUNNING")), (0.03, 0.01, 0.0)),
             ((bad, ok, (b, "RUNNING")), (0.03, 0.02, 0.0)), ((ok, (b, "SUCCESS")), (0.03, 0.02, 0.0)),
             ("SUCCESS",)))
    runs = executions(cb, 10)
    assert want in runs
    # never does a run back to a once b has started
    for run in runs:
        started = [i for i, t in enumerate(run[:-1]) if (b, "RUNNING") in t[0]]
        assert not started or all((a, "RUNNING") not in t[0] for t in run[started[0]:-1])


def _trees() -> list[tuple[BtNode, dict[str, str], str]]:
    move = lambda t, **a: N("MoveL", target=t, **a)  # noqa: E731
    return [
        (N("Fallback", N("ReactiveSequence", N("C"), move("A")), move("C")), {"C": "any"}, "never"),
        (N("Sequence", N("Fallback", N("C1"), N("C2")), move("A"), N("Timeout", move("B"), msec="9")),
         {"C1": "any", "C2": "any"}, "anywhere"),
        (N("RetryUntilSuccessful", N("ReactiveSequence", N("C"), N("SequenceWithMemory", move("A"), move("B"))),
           num_attempts="3"), {"C": "any"}, "never"),
        (N("Parallel", N("Sleep", msec="5"), move("B"), success_count="1"), {}, "anywhere"),
        (N("Repeat", N("IfThenElse", N("C"), move("A"), move("home")), num_cycles="3"), {"C": "any"}, "never"),
    ]


@pytest.mark.parametrize("k", range(5))
def test_the_minimized_model_has_the_executions_of_the_full_one(k):
    tree, outcomes, failure = _trees()[k]
    raw = compile_behaviour(spec(tree, outcomes, motion_failure=failure))
    small = compile_behaviour(spec(tree, outcomes, motion_failure=failure), minimize=True)
    assert small.n_states <= raw.n_states
    assert executions(small, 12) == executions(raw, 12)


def test_set_blackboard_types_a_new_entry_and_converts_into_an_existing_one():
    tree = N("Sequence", N("SetBlackboard", output_key="n", value="41"), N("Script", code="n += 1"),
             N("SetBlackboard", output_key="n", value="7"), N("ScriptCondition", code="n == 7"),
             N("SetBlackboard", output_key="k", value="g"), N("SetBlackboard", output_key="{k}", value="C"),
             N("MoveL", target="{g}"))
    (run,) = executions(compile_behaviour(spec(tree)), 10)
    assert run[0][1] == (0.0, 0.01, 0.0) and run[-1] == ("SUCCESS",)   # g = 'C' through k
    bad = N("Sequence", N("SetBlackboard", output_key="n", value="1"), N("SetBlackboard", output_key="n", value="x"))
    with pytest.raises(BehaviourError, match="value='x' into the int entry 'n'"):
        compile_behaviour(spec(bad))


@pytest.mark.parametrize("value, case, match", [("2", "2", True), ("2", "02", True), ("2", "+2", False),
                                                 ("0.5", ".5", True), ("1", "1.0000001", True), ("a", "A", False)])
def test_switch_cases_compare_as_check_string_equality_does(value, case, match):
    # CheckStringEquality: strings, then std::from_chars ints (no '+'), then reals within float epsilon (1.19e-7)
    tree = N("Switch2", N("AlwaysSuccess", name="hit"), N("AlwaysFailure", name="other"),
             N("AlwaysFailure", name="default"), variable=value, case_1=case, case_2="zzz")
    (run,) = executions(compile_behaviour(spec(tree)), 3)
    assert run[-1] == (("SUCCESS",) if match else ("FAILURE",))


def test_a_tree_too_wide_to_tick_recursively_is_one_line():
    import sys
    tree = N("Sequence", *[N("AlwaysSuccess", name=f"a{i}") for i in range(2000)])
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(1000)   # other modules may raise it; the default makes 2000 siblings too many
    try:
        with pytest.raises(BehaviourError, match=r"task\.xml:1: the tree \(2001 nodes\) nests too deeply"):
            compile_behaviour(spec(tree))
    finally:
        sys.setrecursionlimit(limit)
