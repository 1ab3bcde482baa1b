"""The behaviour compiler against the independent reference interpreter (issue 12, "Trust").

The reference (tests/bt_reference.py) follows BehaviorTree.CPP v4's source node by node; it was written without
reading core/behaviour/compile.py. Hand-worked trees check the reference itself on the subtle cases (the
expected ticks are worked out from the C++ source by hand, in the comments); random trees (tests/bt_random.py)
check that (a) the interpreter's executions up to k ticks are exactly the compiled model's paths up to k ticks
and (b) long random executions of the interpreter are paths of the model. The observable is the contract's: per
tick the leaf events in order and the robot position after it, and the root's final status.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import bt_mutants
import bt_random
import bt_reference as R
from voxcegar.core.behaviour.compile import CompiledBehaviour, compile_behaviour
from voxcegar.core.behaviour.spec import BehaviourSpec, MotionType
from voxcegar.core.behaviour.tree import BehaviourError
from voxcegar.core.behaviour.xml import load_tree
from voxcegar.core.scenario import load_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
# targets of the hand-worked trees, metres; at step 0.1: home -> a is 3 poses, a -> b 2, home -> c 2
TARGETS = {"home": (0.0, 0.0, 0.0), "a": (0.3, 0.0, 0.0), "b": (0.3, 0.2, 0.0), "c": (0.0, 0.2, 0.0)}
S, F, RUN, SKIP = "SUCCESS", "FAILURE", "RUNNING", "SKIPPED"


def model_lts(c: CompiledBehaviour) -> R.Lts:
    """The compiled model as labelled transitions: (the tick's events and position, finished status or None),
    over its states (a pose and the blackboard's variables)."""
    g = c.graph

    def nxt(state):
        u = state[0]
        return [(((tuple((e["node"], e["status"]) for e in c.ticks[(u, v)]), R._rounded(g.positions[v])),
                  c.finished.get(v)), w) for v, w in c.graph.next_states(state)]

    return R.Lts(c.graph.first_state(), nxt)


def spec_of(tmp_path: Path, body: str, *, outcomes: dict[str, str] | None = None, start: str = "home",
            motion_failure: str = "never", extra: str = "") -> BehaviourSpec:
    """A spec for the MainTree ``body`` (XML), MoveL to TARGETS at step 0.1."""
    xml = (f'<root BTCPP_format="4" main_tree_to_execute="MainTree">\n<BehaviorTree ID="MainTree">\n{body}\n'
           f'</BehaviorTree>\n{extra}</root>\n')
    (tmp_path / "main.xml").write_text(xml)
    return BehaviourSpec(tree=load_tree(tmp_path / "main.xml"), motions={"MoveL": MotionType("target", "linear")},
                         outcomes=outcomes or {"IsClear": "any"},
                         targets={k: np.array(v) for k, v in TARGETS.items()}, start=start, step=0.1,
                         motion_failure=motion_failure)


def run(spec: BehaviourSpec, choices: list[int], ticks: int = 20) -> tuple[list[R.Tick], str | None]:
    """The interpreter's execution under the choice sequence ``choices`` (then 0s)."""
    interp, oracle = R.Interpreter(spec), R.ReplayOracle(choices)
    out = []
    for _ in range(ticks):
        obs, _ = interp.tick(oracle)
        out.append(obs)
        if interp.done is not None:
            break
    return out, interp.done


def check(got: tuple[list[R.Tick], str | None], want: list[tuple[list[tuple[str, str]], tuple[float, ...]]],
          final: str | None) -> None:
    ticks, done = got
    assert [list(t[0]) for t in ticks] == [w[0] for w in want]
    assert np.allclose([t[1] for t in ticks], [w[1] for w in want], atol=1e-9)
    assert done == final


def agrees(spec: BehaviourSpec, k: int) -> str | None:
    """None if the compiled model has exactly the interpreter's executions up to k ticks."""
    return R.first_difference(R.reference_lts(spec), model_lts(compile_behaviour(spec)), k)


def third(a, b, i, n):  # the i-th of n equal steps from a to b
    return tuple(float(x) for x in np.asarray(a) + (np.asarray(b) - np.asarray(a)) * i / n)


# -- hand-worked trees: the reference itself ------------------------------------------------------------------

REACTIVE = """<Fallback>
  <ReactiveSequence>
    <IsClear/>
    <MoveL target="a"/>
  </ReactiveSequence>
  <MoveL target="b"/>
</Fallback>"""


def test_reactive_sequence_halts_the_motion_where_the_robot_is(tmp_path):
    # IsClear S, S, F: the ReactiveSequence re-ticks IsClear before the motion every tick; its FAILURE resets the
    # children (MoveL halted at 0.2) and the Fallback starts MoveL b from there in the same tick:
    # |(0.2,0,0) -> (0.3,0.2,0)| = 0.224 -> 3 poses
    spec = spec_of(tmp_path, REACTIVE)
    rs, fb = "MainTree/Fallback/ReactiveSequence", "MainTree/Fallback"
    check(run(spec, [0, 0, 1]), [
        ([(f"{rs}/IsClear", S), (f"{rs}/MoveL", RUN)], (0.1, 0, 0)),
        ([(f"{rs}/IsClear", S), (f"{rs}/MoveL", RUN)], (0.2, 0, 0)),
        ([(f"{rs}/IsClear", F), (f"{fb}/MoveL", RUN)], third((0.2, 0, 0), TARGETS["b"], 1, 3)),
        ([(f"{fb}/MoveL", RUN)], third((0.2, 0, 0), TARGETS["b"], 2, 3)),
        ([(f"{fb}/MoveL", RUN)], TARGETS["b"]),
        ([(f"{fb}/MoveL", S)], TARGETS["b"]),
    ], S)
    # IsClear S x4: MoveL a reaches a at tick 3 (RUNNING) and returns SUCCESS at tick 4 without moving
    check(run(spec, [0, 0, 0, 0]), [
        ([(f"{rs}/IsClear", S), (f"{rs}/MoveL", RUN)], (0.1, 0, 0)),
        ([(f"{rs}/IsClear", S), (f"{rs}/MoveL", RUN)], (0.2, 0, 0)),
        ([(f"{rs}/IsClear", S), (f"{rs}/MoveL", RUN)], (0.3, 0, 0)),
        ([(f"{rs}/IsClear", S), (f"{rs}/MoveL", S)], (0.3, 0, 0)),
    ], S)
    assert agrees(spec, 8) is None


MEMORY = """<Sequence>
  <Script code="n := 0"/>
  <RetryUntilSuccessful num_attempts="3">
    <{seq}>
      <Script code="n += 1"/>
      <IsClear/>
    </{seq}>
  </RetryUntilSuccessful>
  <ScriptCondition code="n == 1"/>
</Sequence>"""


def test_sequence_with_memory_resumes_at_the_failed_child(tmp_path):
    # SequenceWithMemory: the Script succeeds from IDLE with a child left -> wake-up, RUNNING (tick 1). Tick 2:
    # IsClear F keeps idx = 1; the Retry loops in the same tick (its child was RUNNING before) and the sequence
    # resumes at IsClear (S): n was incremented once, so n == 1 holds
    spec = spec_of(tmp_path, MEMORY.format(seq="SequenceWithMemory"))
    q = "MainTree/Sequence/RetryUntilSuccessful/SequenceWithMemory"
    check(run(spec, [1, 0]), [
        ([("MainTree/Sequence/Script", S), (f"{q}/Script", S)], (0, 0, 0)),
        ([(f"{q}/IsClear", F), (f"{q}/IsClear", S), ("MainTree/Sequence/ScriptCondition", S)], (0, 0, 0)),
    ], S)
    assert agrees(spec, 8) is None


def test_sequence_restarts_after_failure(tmp_path):
    # the same with a Sequence: IsClear F resets idx; the Sequence was IDLE before this tick, so the Retry's
    # wake-up ends the tick; tick 2 runs n += 1 again, and n == 1 fails
    spec = spec_of(tmp_path, MEMORY.format(seq="Sequence"))
    q = "MainTree/Sequence/RetryUntilSuccessful/Sequence"
    check(run(spec, [1, 0]), [
        ([("MainTree/Sequence/Script", S), (f"{q}/Script", S), (f"{q}/IsClear", F)], (0, 0, 0)),
        ([(f"{q}/Script", S), (f"{q}/IsClear", S), ("MainTree/Sequence/ScriptCondition", F)], (0, 0, 0)),
    ], F)
    assert agrees(spec, 8) is None


def test_repeat_and_retry_counters(tmp_path):
    # Repeat 3 over an instant Script: each cycle from IDLE wakes up, so one cycle per tick; n == 3 at the end
    spec = spec_of(tmp_path, """<Sequence>
  <Script code="n := 0"/>
  <Repeat num_cycles="3"><Script code="n += 1"/></Repeat>
  <ScriptCondition code="n == 3"/>
</Sequence>""")
    p = "MainTree/Sequence"
    check(run(spec, []), [
        ([(f"{p}/Script", S), (f"{p}/Repeat/Script", S)], (0, 0, 0)),
        ([(f"{p}/Repeat/Script", S)], (0, 0, 0)),
        ([(f"{p}/Repeat/Script", S), (f"{p}/ScriptCondition", S)], (0, 0, 0)),
    ], S)
    assert agrees(spec, 6) is None
    # Retry 2 over a motion that stops: the first attempt fails from IDLE (wake-up), the second from IDLE
    # again ends the attempts: FAILURE at tick 2, the robot never moved
    spec = spec_of(tmp_path, '<RetryUntilSuccessful num_attempts="2"><MoveL target="a"/></RetryUntilSuccessful>',
                   motion_failure="anywhere")
    m = "MainTree/RetryUntilSuccessful/MoveL"
    check(run(spec, [1, 1]), [([(m, F)], (0, 0, 0)), ([(m, F)], (0, 0, 0))], F)
    # a stop after moving: the attempt was RUNNING before, so the Retry starts the next one in the same tick,
    # from where the robot stopped
    check(run(spec, [0, 1, 0]), [
        ([(m, RUN)], (0.1, 0, 0)),
        ([(m, F), (m, RUN)], (0.2, 0, 0)),
    ] + [([(m, RUN)], (0.3, 0, 0)), ([(m, S)], (0.3, 0, 0))], S)
    assert agrees(spec, 8) is None


def test_timeout_expiry(tmp_path):
    # Timeout over MoveL a (3 poses): the timer never fires in the tick it starts; at ticks 2, 3 and 4 it may
    # fire while the motion is RUNNING: halted (no event), FAILURE, the robot where it was
    spec = spec_of(tmp_path, '<Timeout msec="500"><MoveL target="a"/></Timeout>')
    m = "MainTree/Timeout/MoveL"
    want = {
        (((((m, RUN),), (0.1, 0.0, 0.0)), (((), (0.1, 0.0, 0.0)))), F),
        (((((m, RUN),), (0.1, 0.0, 0.0)), (((m, RUN),), (0.2, 0.0, 0.0)), ((), (0.2, 0.0, 0.0))), F),
        (((((m, RUN),), (0.1, 0.0, 0.0)), (((m, RUN),), (0.2, 0.0, 0.0)), (((m, RUN),), (0.3, 0.0, 0.0)),
          ((), (0.3, 0.0, 0.0))), F),
        (((((m, RUN),), (0.1, 0.0, 0.0)), (((m, RUN),), (0.2, 0.0, 0.0)), (((m, RUN),), (0.3, 0.0, 0.0)),
          (((m, S),), (0.3, 0.0, 0.0))), S),
    }
    got = {(tuple((ev, tuple(round(x, 9) for x in p)) for ev, p in ticks), final)
           for ticks, final in R.executions(spec, 8)}
    assert got == want
    assert agrees(spec, 8) is None


def test_if_then_else_ticks_the_condition_once_while_do_else_every_tick(tmp_path):
    # IfThenElse: IsClear S once, then MoveL a to the end whatever IsClear would say (no more choices)
    spec = spec_of(tmp_path, '<IfThenElse><IsClear/><MoveL target="a"/><MoveL target="b"/></IfThenElse>')
    ex = R.executions(spec, 8)
    assert len(ex) == 2
    p = "MainTree/IfThenElse"
    check(run(spec, [0]), [
        ([(f"{p}/IsClear", S), (f"{p}/MoveL[1]", RUN)], (0.1, 0, 0)),
        ([(f"{p}/MoveL[1]", RUN)], (0.2, 0, 0)),
        ([(f"{p}/MoveL[1]", RUN)], (0.3, 0, 0)),
        ([(f"{p}/MoveL[1]", S)], (0.3, 0, 0)),
    ], S)
    assert agrees(spec, 8) is None
    # WhileDoElse: IsClear every tick; F halts MoveL a at 0.1 and starts MoveL b from there:
    # |(0.1,0,0) -> (0.3,0.2,0)| = 0.283 -> 3 poses; S again halts MoveL b and restarts MoveL a from that pose
    spec = spec_of(tmp_path, '<WhileDoElse><IsClear/><MoveL target="a"/><MoveL target="b"/></WhileDoElse>')
    p = "MainTree/WhileDoElse"
    q1 = third((0.1, 0, 0), TARGETS["b"], 1, 3)
    d = float(np.linalg.norm(np.subtract(TARGETS["a"], q1)))
    n = int(np.ceil(d / 0.1 - 1e-9))
    check(run(spec, [0, 1, 0], ticks=3), [
        ([(f"{p}/IsClear", S), (f"{p}/MoveL[1]", RUN)], (0.1, 0, 0)),
        ([(f"{p}/IsClear", F), (f"{p}/MoveL[2]", RUN)], q1),
        ([(f"{p}/IsClear", S), (f"{p}/MoveL[1]", RUN)], third(q1, TARGETS["a"], 1, n)),
    ], None)
    assert len(R.executions(spec, 6)) > 2 ** 5
    assert agrees(spec, 8) is None


def test_switch_on_a_blackboard_value(tmp_path):
    # the Script toggles mode 1 -> 2 -> 1 before the Switch every tick: case_2 starts MoveL b, then case_1
    # halts it and starts MoveL a from where the robot is. |home -> b| = 0.361 -> 4 poses
    spec = spec_of(tmp_path, """<Sequence>
  <Script code="mode := 1"/>
  <ReactiveSequence>
    <Script code="mode := 3 - mode"/>
    <Switch2 variable="{mode}" case_1="1" case_2="2">
      <MoveL target="a"/>
      <MoveL target="b"/>
      <AlwaysFailure/>
    </Switch2>
  </ReactiveSequence>
</Sequence>""")
    p, w = "MainTree/Sequence", "MainTree/Sequence/ReactiveSequence/Switch2"
    q1 = third(TARGETS["home"], TARGETS["b"], 1, 4)
    n = int(np.ceil(np.linalg.norm(np.subtract(TARGETS["a"], q1)) / 0.1 - 1e-9))
    check(run(spec, [], ticks=2), [
        ([(f"{p}/Script", S), (f"{p}/ReactiveSequence/Script", S), (f"{w}/MoveL[2]", RUN)], q1),
        ([(f"{p}/ReactiveSequence/Script", S), (f"{w}/MoveL[1]", RUN)], third(q1, TARGETS["a"], 1, n)),
    ], None)
    assert agrees(spec, 10) is None
    # no case matches: the default child
    spec = spec_of(tmp_path, """<Sequence>
  <Script code="mode := 7"/>
  <Switch2 variable="{mode}" case_1="1" case_2="2"><MoveL target="a"/><MoveL target="b"/><IsClear/></Switch2>
</Sequence>""", outcomes={"IsClear": "failure"})
    check(run(spec, []), [([("MainTree/Sequence/Script", S), ("MainTree/Sequence/Switch2/IsClear", F)],
                           (0, 0, 0))], F)
    assert agrees(spec, 4) is None


def test_skip_if_and_while(tmp_path):
    # _skipIf true: the leaf is SKIPPED (an event), the Sequence goes on. _while on a RUNNING motion is checked
    # every tick: once false the motion is halted where it is and SKIPPED, and the ReactiveSequence (not all
    # skipped) succeeds
    spec = spec_of(tmp_path, """<Sequence>
  <Script code="flag := true"/>
  <AlwaysSuccess _skipIf="flag"/>
  <ReactiveSequence>
    <Fallback><IsClear/><Script code="flag := false"/></Fallback>
    <MoveL target="a" _while="flag"/>
  </ReactiveSequence>
</Sequence>""")
    p, r = "MainTree/Sequence", "MainTree/Sequence/ReactiveSequence"
    check(run(spec, [0, 1]), [
        ([(f"{p}/Script", S), (f"{p}/AlwaysSuccess", SKIP), (f"{r}/Fallback/IsClear", S), (f"{r}/MoveL", RUN)],
         (0.1, 0, 0)),
        ([(f"{r}/Fallback/IsClear", F), (f"{r}/Fallback/Script", S), (f"{r}/MoveL", SKIP)], (0.1, 0, 0)),
    ], S)
    assert agrees(spec, 8) is None


def test_a_motion_as_while_do_else_condition_keeps_its_success(tmp_path):
    # StatefulActionNode::tick on a node left SUCCESS (WhileDoElse does not reset its condition while the body
    # runs) returns SUCCESS again without onStart: the robot is not sent back to c
    spec = spec_of(tmp_path, '<WhileDoElse><MoveL target="c"/><MoveL target="b"/></WhileDoElse>')
    p = "MainTree/WhileDoElse"
    check(run(spec, []), [
        ([(f"{p}/MoveL[1]", RUN)], (0, 0.1, 0)),
        ([(f"{p}/MoveL[1]", RUN)], (0, 0.2, 0)),
        ([(f"{p}/MoveL[1]", S), (f"{p}/MoveL[2]", RUN)], (0.1, 0.2, 0)),
        ([(f"{p}/MoveL[1]", S), (f"{p}/MoveL[2]", RUN)], (0.2, 0.2, 0)),
        ([(f"{p}/MoveL[1]", S), (f"{p}/MoveL[2]", RUN)], (0.3, 0.2, 0)),
        ([(f"{p}/MoveL[1]", S), (f"{p}/MoveL[2]", S)], (0.3, 0.2, 0)),
    ], S)
    assert agrees(spec, 8) is None


def test_subtree_ports(tmp_path):
    # a literal port is the subtree's own entry, set when the tree is created; a remapped port is the parent's
    spec = spec_of(tmp_path, """<Sequence>
  <Script code="g := 'c'"/>
  <SubTree ID="Go" goal="a"/>
  <SubTree ID="Go" goal="{g}"/>
</Sequence>""", extra='<BehaviorTree ID="Go"><MoveL target="{goal}"/></BehaviorTree>\n')
    # Go[1]: goal = 'a' (set at creation), 3 poses to a, SUCCESS; Go[2] in the same tick: goal is g = 'c',
    # |a -> c| = 0.361 -> 4 poses
    p = "MainTree/Sequence"
    m1, m2 = f"{p}/Go[1]/MoveL", f"{p}/Go[2]/MoveL"
    check(run(spec, []), [
        ([(f"{p}/Script", S), (m1, RUN)], (0.1, 0, 0)),
        ([(m1, RUN)], (0.2, 0, 0)),
        ([(m1, RUN)], (0.3, 0, 0)),
        ([(m1, S), (m2, RUN)], third(TARGETS["a"], TARGETS["c"], 1, 4)),
        ([(m2, RUN)], third(TARGETS["a"], TARGETS["c"], 2, 4)),
        ([(m2, RUN)], third(TARGETS["a"], TARGETS["c"], 3, 4)),
        ([(m2, RUN)], TARGETS["c"]),
        ([(m2, S)], TARGETS["c"]),
    ], S)
    assert agrees(spec, 12) is None



def model_run(spec: BehaviourSpec, ticks: int = 20) -> tuple[list[R.Tick], str | None]:
    """The compiled model's one execution of a tree without choices: its ticks and the root's final status."""
    lts = model_lts(compile_behaviour(spec))
    s, out = lts.start, []
    for _ in range(ticks):
        (((obs, final), t),) = lts.next(s)
        out.append(obs)
        if final is not None:
            return out, final
        s = t
    return out, None


GO = '<BehaviorTree ID="Go"><Sequence><MoveL target="{goal}"/><Script code="goal := \'c\'"/></Sequence></BehaviorTree>\n'


def test_a_literal_port_is_set_once_when_the_tree_is_created(tmp_path):
    # xml_parsing.cpp XMLParser::PImpl::recursivelyCreateSubtree: goal="a" is new_bb->set("goal", "a") when the
    # tree is created; subtree_node.cpp SubTreeNode::tick writes no port. Cycle 1 of the Repeat: MoveL to a
    # (3 poses), then the Script overwrites the subtree's goal with 'c'. Tick 4: MoveL SUCCESS, Script SUCCESS,
    # Sequence and SubTree SUCCESS; the SubTree was RUNNING before this tick, so Repeat (repeat_node.cpp) loops
    # on in the same tick without the wake-up: the SubTree starts again, its goal is still 'c' (nothing sets it
    # back to 'a'), and MoveL starts from a to c: |a -> c| = 0.361 -> 4 poses; cycle 2 ends at c.
    # (Were the literal set again at each start, tick 4 would be MoveL S at a, Script S, MoveL S, Script S.)
    spec = spec_of(tmp_path, '<Repeat num_cycles="2"><SubTree ID="Go" goal="a"/></Repeat>', extra=GO)
    p = "MainTree/Repeat/Go/Sequence"
    mv, sc = f"{p}/MoveL", f"{p}/Script"
    a, c = TARGETS["a"], TARGETS["c"]
    want = [
        ([(mv, RUN)], (0.1, 0, 0)),
        ([(mv, RUN)], (0.2, 0, 0)),
        ([(mv, RUN)], a),
        ([(mv, S), (sc, S), (mv, RUN)], third(a, c, 1, 4)),
        ([(mv, RUN)], third(a, c, 2, 4)),
        ([(mv, RUN)], third(a, c, 3, 4)),
        ([(mv, RUN)], c),
        ([(mv, S), (sc, S)], c),
    ]
    check(run(spec, []), want, S)
    check(model_run(spec), want, S)
    assert agrees(spec, 12) is None


def test_a_literal_port_stays_the_subtrees_own_entry_under_autoremap(tmp_path):
    # recursivelyCreateSubtree sets a literal with autoremapping switched off (enableAutoRemapping(false)), so
    # Blackboard::createEntryImpl creates goal in the subtree's own storage; Blackboard::getEntry looks there
    # before any remapping, so inside Go goal is 'a' and the parent's goal stays 'c'. Go's MoveL goes to a
    # (3 poses); the parent's MoveL then reads its own goal 'c': a -> c, 4 poses.
    spec = spec_of(tmp_path, """<Sequence>
  <Script code="goal := 'c'"/>
  <SubTree ID="Go" _autoremap="true" goal="a"/>
  <MoveL target="{goal}"/>
</Sequence>""", extra='<BehaviorTree ID="Go"><MoveL target="{goal}"/></BehaviorTree>\n')
    p = "MainTree/Sequence"
    m1, m2 = f"{p}/Go/MoveL", f"{p}/MoveL"
    a, c = TARGETS["a"], TARGETS["c"]
    want = [
        ([(f"{p}/Script", S), (m1, RUN)], (0.1, 0, 0)),
        ([(m1, RUN)], (0.2, 0, 0)),
        ([(m1, RUN)], a),
        ([(m1, S), (m2, RUN)], third(a, c, 1, 4)),
        ([(m2, RUN)], third(a, c, 2, 4)),
        ([(m2, RUN)], third(a, c, 3, 4)),
        ([(m2, RUN)], c),
        ([(m2, S)], c),
    ]
    check(run(spec, []), want, S)
    check(model_run(spec), want, S)
    assert agrees(spec, 12) is None

def test_run_once_remembers_and_on_halted_runs(tmp_path):
    # RunOnce then_skip=false under Repeat 3: IsClear S once (tick 1); the next cycles return the remembered
    # SUCCESS without ticking the child (no events), one per tick by the Repeat's wake-up
    spec = spec_of(tmp_path, """<Repeat num_cycles="3">
  <RunOnce then_skip="false"><IsClear/></RunOnce>
</Repeat>""")
    check(run(spec, [0]), [([("MainTree/Repeat/RunOnce/IsClear", S)], (0, 0, 0)), ([], (0, 0, 0)),
                           ([], (0, 0, 0))], S)
    check(run(spec, [1]), [([("MainTree/Repeat/RunOnce/IsClear", F)], (0, 0, 0))], F)
    assert agrees(spec, 6) is None
    # _onHalted runs when the ReactiveSequence halts the RUNNING motion, not when it never started
    spec = spec_of(tmp_path, """<Sequence>
  <Script code="n := 0"/>
  <Fallback>
    <ReactiveSequence>
      <IsClear/>
      <MoveL target="a" _onHalted="n := 5"/>
    </ReactiveSequence>
    <ScriptCondition code="n == 5"/>
  </Fallback>
</Sequence>""")
    p, r = "MainTree/Sequence", "MainTree/Sequence/Fallback/ReactiveSequence"
    check(run(spec, [0, 1]), [
        ([(f"{p}/Script", S), (f"{r}/IsClear", S), (f"{r}/MoveL", RUN)], (0.1, 0, 0)),
        ([(f"{r}/IsClear", F), (f"{p}/Fallback/ScriptCondition", S)], (0.1, 0, 0)),
    ], S)
    check(run(spec, [1]), [([(f"{p}/Script", S), (f"{r}/IsClear", F), (f"{p}/Fallback/ScriptCondition", F)],
                            (0, 0, 0))], F)
    assert agrees(spec, 8) is None


def test_parallel_counts_skipped_children_with_a_negative_threshold(tmp_path):
    # success_count -1: all 2 children; the skipped one counts towards it in each tick it is skipped, so the
    # Parallel succeeds in the tick the motion does
    spec = spec_of(tmp_path, '<Parallel><MoveL target="a"/><AlwaysSuccess _skipIf="true"/></Parallel>')
    m, a = "MainTree/Parallel/MoveL", "MainTree/Parallel/AlwaysSuccess"
    check(run(spec, []), [([(m, RUN), (a, SKIP)], (0.1, 0, 0)), ([(m, RUN), (a, SKIP)], (0.2, 0, 0)),
                          ([(m, RUN), (a, SKIP)], (0.3, 0, 0)), ([(m, S), (a, SKIP)], (0.3, 0, 0))], S)
    assert agrees(spec, 6) is None


def test_delay_waits_a_nondeterministic_number_of_ticks(tmp_path):
    # the first tick starts the timer (RUNNING, no event); from the second the timer may have expired, then
    # the child runs every tick
    spec = spec_of(tmp_path, '<Delay delay_msec="100"><MoveL target="a"/></Delay>')
    m = "MainTree/Delay/MoveL"
    got = {tuple((ev, tuple(round(x, 9) for x in p)) for ev, p in ticks) for ticks, _ in R.executions(spec, 3)}
    assert got == {
        (((), (0.0, 0.0, 0.0)), ((), (0.0, 0.0, 0.0)), ((), (0.0, 0.0, 0.0))),
        (((), (0.0, 0.0, 0.0)), ((), (0.0, 0.0, 0.0)), (((m, RUN),), (0.1, 0.0, 0.0))),
        (((), (0.0, 0.0, 0.0)), (((m, RUN),), (0.1, 0.0, 0.0)), (((m, RUN),), (0.2, 0.0, 0.0))),
    }
    assert agrees(spec, 8) is None


def test_keep_running_until_failure_over_a_skipped_child(tmp_path):
    # keep_running_until_failure_node.h: a SKIPPED child falls to `return status()`, RUNNING (set at the start
    # of its tick): the Sequence never reaches AlwaysFailure, every tick the same
    spec = spec_of(tmp_path, """<Sequence>
  <KeepRunningUntilFailure><AlwaysSuccess _skipIf="true"/></KeepRunningUntilFailure>
  <AlwaysFailure/>
</Sequence>""")
    check(run(spec, [], ticks=3), [([("MainTree/Sequence/KeepRunningUntilFailure/AlwaysSuccess", SKIP)], (0, 0, 0))]
          * 3, None)
    assert agrees(spec, 5) is None


PRECONDITION = """<Sequence>
  <Script code="flag := true"/>
  <ReactiveSequence>
    <Script code="flag := !flag"/>
    <Precondition if="!flag"><MoveL target="a"/></Precondition>
  </ReactiveSequence>
</Sequence>"""

PRECONDITION_HALT = """<Sequence>
  <Script code="flag := false"/>
  <RetryUntilSuccessful num_attempts="2">
    <ReactiveSequence>
      <IsClear/>
      <Precondition if="!flag">
        <Sequence><Script code="flag := true"/><MoveL target="a"/></Sequence>
      </Precondition>
    </ReactiveSequence>
  </RetryUntilSuccessful>
</Sequence>"""


def test_precondition_is_checked_until_the_child_starts(tmp_path):
    # the Script flips flag before the Precondition each tick: true at tick 1 (flag false) starts MoveL a;
    # at tick 2 flag is true, but the child is running, so `if` is not evaluated again
    spec = spec_of(tmp_path, PRECONDITION)
    p, r = "MainTree/Sequence", "MainTree/Sequence/ReactiveSequence"
    check(run(spec, [], ticks=2), [
        ([(f"{p}/Script", S), (f"{r}/Script", S), (f"{r}/Precondition/MoveL", RUN)], (0.1, 0, 0)),
        ([(f"{r}/Script", S), (f"{r}/Precondition/MoveL", RUN)], (0.2, 0, 0)),
    ], None)
    assert agrees(spec, 8) is None
    # halted (IsClear F at tick 2) the Precondition keeps _children_running (script_precondition.h has no
    # halt()): the Retry's second attempt in that tick skips `if` (now false) and restarts its child
    spec = spec_of(tmp_path, PRECONDITION_HALT)
    r = "MainTree/Sequence/RetryUntilSuccessful/ReactiveSequence"
    q = f"{r}/Precondition/Sequence"
    check(run(spec, [0, 1, 0], ticks=2), [
        ([("MainTree/Sequence/Script", S), (f"{r}/IsClear", S), (f"{q}/Script", S), (f"{q}/MoveL", RUN)],
         (0.1, 0, 0)),
        ([(f"{r}/IsClear", F), (f"{r}/IsClear", S), (f"{q}/Script", S), (f"{q}/MoveL", RUN)], (0.2, 0, 0)),
    ], None)
    assert agrees(spec, 8) is None


SWM_HALT = """<RetryUntilSuccessful num_attempts="3">
  <ReactiveSequence>
    <IsClear/>
    <SequenceWithMemory>
      <MoveL target="a"/>
      <MoveL target="b"/>
    </SequenceWithMemory>
  </ReactiveSequence>
</RetryUntilSuccessful>"""


def test_sequence_with_memory_keeps_its_index_when_halted(tmp_path):
    # BehaviorTree.CPP since f3a6c429 ("don't reset SequenceWithMemory when halted"): halt() is
    # ControlNode::halt() only. IsClear S x4 takes the robot to a and starts MoveL b (tick 4: a's SUCCESS came
    # from RUNNING, no wake-up); tick 5 IsClear F halts the sequence at idx 1, the Retry loops at once, IsClear S,
    # and the sequence resumes with MoveL b from (0.3, 0.1, 0): one pose, to b
    spec = spec_of(tmp_path, SWM_HALT)
    r = "MainTree/RetryUntilSuccessful/ReactiveSequence"
    q = f"{r}/SequenceWithMemory"
    check(run(spec, [0, 0, 0, 0, 1, 0, 0]), [
        ([(f"{r}/IsClear", S), (f"{q}/MoveL[1]", RUN)], (0.1, 0, 0)),
        ([(f"{r}/IsClear", S), (f"{q}/MoveL[1]", RUN)], (0.2, 0, 0)),
        ([(f"{r}/IsClear", S), (f"{q}/MoveL[1]", RUN)], (0.3, 0, 0)),
        ([(f"{r}/IsClear", S), (f"{q}/MoveL[1]", S), (f"{q}/MoveL[2]", RUN)], (0.3, 0.1, 0)),
        ([(f"{r}/IsClear", F), (f"{r}/IsClear", S), (f"{q}/MoveL[2]", RUN)], (0.3, 0.2, 0)),
        ([(f"{r}/IsClear", S), (f"{q}/MoveL[2]", S)], (0.3, 0.2, 0)),
    ], S)
    # the tree tells the two readings apart: with the index reset, tick 5 restarts MoveL a
    assert R.first_difference(R.reference_lts(spec), R.reference_lts(spec, "swm-halt-resets"), 8) is not None


def test_compiler_sequence_with_memory_keeps_its_index_when_halted(tmp_path):
    # an xfail until 37249e7: the compiler reset the index on halt (found by the random cross-check)
    assert agrees(spec_of(tmp_path, SWM_HALT), 8) is None


def test_two_motions_under_a_parallel_are_an_error(tmp_path):
    spec = spec_of(tmp_path, '<Parallel><MoveL target="a"/><MoveL target="b"/></Parallel>')
    with pytest.raises(BehaviourError, match="two motions"):
        R.Interpreter(spec).tick(R.ReplayOracle([]))
    with pytest.raises(BehaviourError, match="two motions"):
        compile_behaviour(spec)


@pytest.mark.parametrize("body, match", [
    ('<MoveL target="{nowhere}"/>', "unset entry 'nowhere'"),
    ('<MoveL target="zzz"/>', "zzz"),
    ('<Sequence><Script code="g := 3"/><MoveL target="{g}"/></Sequence>', "target"),
    ('<Fallback><IsClear/><ScriptCondition code="n == 1"/></Fallback>', "unset entry 'n'"),
])
def test_errors_both_raise(tmp_path, body, match):
    # reachable only after IsClear fails in the last case: the interpreter meets it in some execution
    spec = spec_of(tmp_path, body)
    err = R.first_error(spec, 3)
    assert err is not None and match in str(err)
    with pytest.raises(BehaviourError):
        compile_behaviour(spec)


def test_replay_and_merged_exploration_agree(tmp_path):
    # the interpreter's state save/restore: every execution replayed from the start equals the language of the
    # merged-state graph (a state that forgot a field would merge executions with different futures)
    for seed in range(40):
        (tmp_path / str(seed)).mkdir()
        spec = bt_random.random_case(seed).spec(tmp_path / str(seed))
        assert R.executions(spec, 7) == R.language(R.reference_lts(spec), 7), seed


def test_execution_sets_equal_literally(tmp_path):
    # the contract's statement itself on small trees: the set of replayed executions up to 7 ticks is the set of
    # the model's paths up to 7 ticks (first_difference, used on the rest, is the same comparison done lazily)
    for seed in range(40, 80):
        (tmp_path / str(seed)).mkdir()
        spec = bt_random.random_case(seed, depth=3, max_nodes=12).spec(tmp_path / str(seed))
        assert R.executions(spec, 7) == R.language(model_lts(compile_behaviour(spec)), 7), seed


# -- random trees: the cross-check ------------------------------------------------------------------------------

def cross_check(seed: int, k: int, depth: int, max_nodes: int, runs: int, ticks: int, tmp_path: Path) -> None:
    case = bt_random.random_case(seed, depth=depth, max_nodes=max_nodes)
    spec = case.spec(tmp_path)
    try:
        compiled = compile_behaviour(spec)
    except BehaviourError as e:
        if "reachable states" in str(e):
            pytest.skip(f"seed {seed}: {e}")
        if "two motions" not in str(e):
            raise
        # a moving Parallel that finishes in the tick it moved, then another motion: both must refuse the tree
        err = R.first_error(spec, 40)
        assert err is not None and "two motions" in str(err), f"seed {seed}: only the compiler refuses: {e}"
        return
    model, ref = model_lts(compiled), R.reference_lts(spec)
    diff = R.first_difference(ref, model, k)
    if diff is not None:
        # a diagnosis: is the model the interpreter with a deviation met before?
        why = [v for v in R.VARIANTS if R.first_difference(R.reference_lts(spec, v), model, k) is None]
        raise AssertionError(f"seed {seed} (the model behaves as the variant {why} of the reference):\n{diff}\n"
                             f"{case.files}" if why else f"seed {seed}:\n{diff}\n{case.files}")
    rng = np.random.default_rng(seed)
    for _ in range(runs):
        r = R.random_run(spec, rng, ticks)
        # positions within 1e-8 m: the model's representative of merged configurations may round the other
        # way at 1e-9 (R.Snap); the events and statuses match exactly
        drift = R.is_run(model, r, tol=1e-8)
        assert drift is not None, f"seed {seed}: a random run of {len(r)} ticks is no path of the model"


@pytest.mark.parametrize("name", ["collision", "near_miss", "safe",
                                  pytest.param("interrupted", marks=pytest.mark.slow)])   # 4,281 states: 5 s
def test_the_examples_have_the_same_executions_of_every_length(name):
    # examples/pick_and_place_bt through the scenario (its own spec and compiled model): compared without a
    # bound, until the subset construction saturates, so every execution of any length agrees
    sc = load_scenario(EXAMPLES / "pick_and_place_bt" / f"{name}.toml")
    model = model_lts(sc.behaviour)
    assert R.first_difference(R.reference_lts(sc.behaviour_spec), model, None) is None
    rng = np.random.default_rng(0)
    for _ in range(5):
        assert R.is_run(model, R.random_run(sc.behaviour_spec, rng, 600), tol=1e-8) is not None


def test_snap_absorbs_the_rounding_flip_only():
    snap = R.Snap()
    assert snap((0.18, 0.08, 0.0)) == (0.18, 0.08, 0.0)
    assert snap((0.180000001, 0.080000001, 0.0)) == (0.18, 0.08, 0.0)   # seen in the model (seed 10577)
    assert snap((0.180001, 0.08, 0.0)) == (0.180001, 0.08, 0.0)
    assert snap.largest == pytest.approx(1e-9)


def test_long_runs_through_merged_positions(tmp_path):
    # seed 10577 (depth 5): after 71 ticks of halted and restarted motions the model's position representative
    # rounded to 0.180000001 where the interpreter has 0.18 (at 37249e7); within 1e-8 m every run of 1000 ticks
    # is a path, and the positions never differ by more than that rounding
    case = bt_random.random_case(10577, depth=5, max_nodes=30)
    spec = case.spec(tmp_path)
    model = model_lts(compile_behaviour(spec))
    rng = np.random.default_rng(10577)
    run = R.random_run(spec, rng, 200)
    drift = R.is_run(model, run, tol=1e-8)
    assert drift is not None and drift <= 1e-9 + 1e-15
    for _ in range(3):
        assert R.is_run(model, R.random_run(spec, rng, 1000), tol=1e-8) is not None


@pytest.mark.parametrize("seed", range(400))
def test_random_trees(seed, tmp_path):
    cross_check(seed, k=10, depth=4, max_nodes=22, runs=3, ticks=120, tmp_path=tmp_path)


@pytest.mark.parametrize("seed", range(300, 340))
def test_random_trees_on_an_arm(seed, tmp_path):
    # the same trees on a planar two-link arm: joint-space paths (spec.sample), tool points (spec.point)
    case = bt_random.random_case(seed, depth=4, max_nodes=22)
    spec = case.spec(tmp_path, arm=True)
    assert agrees(spec, 10) is None


@pytest.mark.slow
@pytest.mark.parametrize("block", range(20))
def test_random_trees_sweep(block, tmp_path):
    # 2,000 bigger trees, 12 ticks deep; differences are collected per block
    bad = []
    for seed in range(10_000 + 100 * block, 10_000 + 100 * (block + 1)):
        folder = tmp_path / str(seed)
        folder.mkdir()
        try:
            cross_check(seed, k=12, depth=5, max_nodes=30, runs=2, ticks=200, tmp_path=folder)
        except pytest.skip.Exception:
            continue
        except AssertionError as e:
            bad.append(str(e)[-3000:])
    assert not bad, "\n".join(bad)


# -- the tests' own strength: every mutant of the reference is told apart ----------------------------------------

HAND_TESTS = [test_reactive_sequence_halts_the_motion_where_the_robot_is,
              test_sequence_with_memory_resumes_at_the_failed_child, test_sequence_restarts_after_failure,
              test_repeat_and_retry_counters, test_timeout_expiry,
              test_if_then_else_ticks_the_condition_once_while_do_else_every_tick, test_switch_on_a_blackboard_value,
              test_skip_if_and_while, test_a_motion_as_while_do_else_condition_keeps_its_success, test_subtree_ports,
              test_run_once_remembers_and_on_halted_runs, test_parallel_counts_skipped_children_with_a_negative_threshold,
              test_delay_waits_a_nondeterministic_number_of_ticks, test_precondition_is_checked_until_the_child_starts,
              test_sequence_with_memory_keeps_its_index_when_halted,
              test_keep_running_until_failure_over_a_skipped_child]


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(bt_mutants.MUTANTS))
def test_every_mutant_is_told_apart(name, tmp_path, monkeypatch):
    # a plausible misreading of the C++ swapped into the reference must fail a hand-worked test (their
    # expectations come from the C++ source) or differ on one of the fast random trees; which one is reported
    classes = bt_mutants.MUTANTS[name]
    killers = []
    with monkeypatch.context() as m:
        for kind, cls in classes.items():
            m.setitem(R._BUILTIN, kind, cls)
        for i, test in enumerate(HAND_TESTS):
            folder = tmp_path / f"hand{i}"
            folder.mkdir()
            try:
                test(folder)
            except (AssertionError, BehaviourError):
                killers.append(test.__name__)
    seeds = []
    for seed in range(400):
        folder = tmp_path / str(seed)
        folder.mkdir()
        spec = bt_random.random_case(seed, depth=4, max_nodes=22).spec(folder)
        try:
            if R.first_difference(R.reference_lts(spec), R.reference_lts(spec, classes), 10) is not None:
                seeds.append(seed)
        except BehaviourError:
            continue
    print(f"{name}: hand-worked {killers}; random seeds {len(seeds)}/400 {seeds[:10]}")
    assert killers or seeds, f"no tree tells the mutant {name!r} from the reference"
