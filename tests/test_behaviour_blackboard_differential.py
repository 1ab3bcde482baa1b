"""Scenes from bench/differential_bt.py: the symbolic compile (the entries as model variables) against the
explicit product (``compile_behaviour(spec, symbolic=False)``) on every backend: the same verdict, the same
shortest length, and a counterexample that is a path of its model (``PoseGraph.moves`` with its values)."""

from __future__ import annotations

import time

import pytest

from conftest import require_backend
from voxcegar.core import plugins
from voxcegar.core.behaviour.compile import compile_behaviour
from voxcegar.core.loop import problem_from, run
from voxcegar.core.scenario import load_scenario

TOML = """\
name = "{name}"
[environment]
boxes = [{boxes}]
bounds = {{min = [0.0, 0.0, 0.0], size = 1.6}}
resolution = {res}
[robot]
radius = {radius}
[motion]
step = {step}
[behaviour]
tree = "main.xml"
start = "{start}"
[behaviour.motions]
MoveL = {{ port = "target", path = "linear" }}
[behaviour.outcomes]
Sensor = "any"
[targets]
{targets}
"""

CORNERS = {"targets": 'home = [0.2, 0.2, 0.2]\na = [0.8, 0.2, 0.2]\nb = [0.8, 0.8, 0.2]\nc = [0.2, 0.8, 0.2]\n'
                      'block = [1.3, 1.3, 1.3]',
           "boxes": "{min = [1.2, 1.2, 1.2], max = [1.45, 1.45, 1.45]}", "res": 16, "radius": 0.04, "step": 0.2,
           "start": "home"}

# SetBlackboard's output_key through an entry: which entry gets the block's name alternates with key, and the
# motion to {y} reaches the block only in the cycle after y was written (the third motion out)
KEYED = """\
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
      <Script code="key := 'x'; x := 'a'; y := 'b'"/>
      <Repeat num_cycles="3">
        <Sequence>
          <SetBlackboard output_key="{key}" value="block"/>
          <Script code="key := key == 'x' ? 'y' : 'x'"/>
          <MoveL target="{y}"/>
          <MoveL target="home"/>
        </Sequence>
      </Repeat>
    </Sequence>
  </BehaviorTree>
</root>
"""

# four flags, each set or not by a sensor: the block is reached only when all four are (a conjunction of four
# guards); the product has a tree state per valuation, the symbolic compile four variables
FLAGS = """\
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
      <Script code="f0 := false; f1 := false; f2 := false; f3 := false"/>
      <MoveL target="a"/>
      <Fallback><Inverter><Sensor/></Inverter><Script code="f0 := true"/></Fallback>
      <Fallback><Inverter><Sensor/></Inverter><Script code="f1 := true"/></Fallback>
      <Fallback><Inverter><Sensor/></Inverter><Script code="f2 := true"/></Fallback>
      <Fallback><Inverter><Sensor/></Inverter><Script code="f3 := true"/></Fallback>
      <IfThenElse>
        <ScriptCondition code="f0 &amp;&amp; f1 &amp;&amp; f2 &amp;&amp; f3"/>
        <MoveL target="block"/>
        <MoveL target="c"/>
      </IfThenElse>
    </Sequence>
  </BehaviorTree>
</root>
"""

# bench/differential_bt.py scene 141: the symbolic compile has 958 tree states (the product 77: forking on
# the values reaches tree states no execution does) and 3451 guarded steps; the explicit backend's one
# vectorised pass over every state of pose x variables evaluated the step choice (a case with a branch per
# guarded step) on 276k states x 12 inputs and did not return for minutes, past any time limit
SCENE_141 = """\
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence>
      <Script code="k := 0; f := false; g := true; goal := 'a'; m := 0"/>
      <MoveL target="home"/>
      <Script code="s := 'y'"/>
      <Repeat num_cycles="2">
        <Sequence>
          <MoveL target="c" _skipIf="f != g"/>
          <SequenceWithMemory>
            <Parallel success_count="-1" failure_count="1">
              <Repeat num_cycles="2">
                <Sequence><Script code="s := f ? 'x' : 'y'"/><Sleep msec="100"/></Sequence>
              </Repeat>
              <MoveL target="{goal}"/>
            </Parallel>
            <Parallel success_count="-1" failure_count="1">
              <Repeat num_cycles="2">
                <Sequence><Script code="s := 'z'"/><Sleep msec="100"/></Sequence>
              </Repeat>
              <Repeat num_cycles="2">
                <Sequence><Script code="m := k * 2"/><Script code="goal := 'home'"/></Sequence>
              </Repeat>
            </Parallel>
            <Switch3 variable="{s}" case_1="x" case_2="y" case_3="z">
              <SequenceWithMemory><Sensor/><Sensor/></SequenceWithMemory>
              <SetBlackboard output_key="goal" value="a"/>
              <SubTree ID="Go" target="{goal}" flag="{f}"/>
              <IfThenElse>
                <ScriptCondition code="k == 1"/>
                <Script code="m := k * 2"/>
                <Script code="s := f ? 'x' : 'y'"/>
              </IfThenElse>
            </Switch3>
          </SequenceWithMemory>
        </Sequence>
      </Repeat>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Go">
    <Sequence>
      <ScriptCondition code="flag || !flag"/>
      <MoveL target="{target}" _skipIf="flag"/>
      <Script code="flag := !flag"/>
    </Sequence>
  </BehaviorTree>
</root>
"""
SCENE_141_CELL = {
    "targets": "home = [1.251, 1.311, 1.222]\na = [1.110, 0.722, 0.387]\nb = [1.104, 0.405, 0.407]\n"
               "c = [0.289, 0.876, 0.477]",
    "boxes": "{min = [0.406, 0.616, 0.387], max = [0.610, 0.767, 0.513]}, "
             "{min = [0.619, 0.494, 0.331], max = [0.708, 0.713, 0.542]}, "
             "{min = [1.216, 1.078, 0.526], max = [1.349, 1.260, 0.661]}",
    "res": 32, "radius": 0.06, "step": 0.15, "start": "a"}


def write(tmp_path, xml, cell):
    (tmp_path / "main.xml").write_text(xml)
    f = tmp_path / "s.toml"
    f.write_text(TOML.format(name=tmp_path.name, **cell))
    return f


def verify(path, backend, symbolic, timeout=60.0):
    sc = load_scenario(path)
    sc.behaviour = compile_behaviour(sc.behaviour_spec, symbolic=symbolic)
    problem = problem_from(sc, None, source=str(path))
    b = plugins.get_backend(backend)()
    o = run(problem, b, plugins.get_refiner("single")(), plugins.get_encoding(type(b).preferred_encoding)(), 2,
            timeout=timeout)
    return sc.behaviour, o


def assert_a_path(graph, cex):
    poses = cex.poses.tolist()
    names = sorted(graph.variables)
    assert poses[0] == graph.start
    assert all(int(cex.values[x][0]) == graph.initial[x] for x in names)
    for k in range(len(poses) - 1):
        here = {x: int(cex.values[x][k]) for x in names}
        there = {x: int(cex.values[x][k + 1]) for x in names}
        assert any(q == poses[k + 1] and new == there for _, q, new in graph.moves(poses[k], here)), k


@pytest.mark.parametrize("backend", ["explicit", "nusmv", "bmc"])
@pytest.mark.parametrize("name, xml, length", [("keyed", KEYED, 19), ("flags", FLAGS, 12)])
def test_the_symbolic_compile_and_the_product_agree(tmp_path, backend, name, xml, length):
    cls = require_backend(backend)
    path = write(tmp_path, xml, CORNERS)
    got = {}
    for symbolic in (True, False):
        cb, o = verify(path, backend, symbolic)
        assert o.verdict.value == "unsafe", o.reason
        cex = o.counterexample
        assert cex.real
        if cb.graph.variables:
            assert_a_path(o.graph, cex)
        got[symbolic] = cex.length
        if symbolic:
            assert cb.graph.variables and cb.graph.guards
            events = cb.behaviour_of(cex.poses.tolist(), cex.values)
            assert events and all("blackboard" in e for e in events)
            if name == "keyed":   # the motion into the block runs once y holds its name (an event's values are
                # its tick's start: the first tick's, before the Script, are empty)
                assert events[0]["blackboard"] == {} and events[-1]["node"].endswith("MoveL[1]")
                assert events[-1]["blackboard"] == {"key": "x", "x": "block", "y": "block"}
            else:   # the tick that chose the block saw every flag set
                last = [e for e in events if "IfThenElse" in e["node"]][-1]
                assert last["blackboard"] == {"f0": True, "f1": True, "f2": True, "f3": True}
    if "shortest" in cls.capabilities:
        assert got[True] == got[False] == length


def test_a_guarded_step_choice_over_many_states_is_searched_by_layers(tmp_path):
    """Scene 141: SAFE on explicit within the time limit (the product says SAFE in a second); before, the
    explicit backend evaluated the guarded step choice on every state of pose x variables at once."""
    from voxcegar.core import explore
    path = write(tmp_path, SCENE_141, SCENE_141_CELL)
    cb = compile_behaviour(load_scenario(path).behaviour_spec, symbolic=True)
    assert cb.n_states > 500 and len(cb.graph.guards) > 3000 and len(cb.graph.variables) == 6
    t0 = time.perf_counter()
    _, o = verify(path, "explicit", True, timeout=50.0)
    assert o.verdict.value == "safe", o.reason
    assert time.perf_counter() - t0 < 50.0
    assert explore.WHOLE_GRAPH_WORK > 0


def test_auto_takes_the_product_where_the_variables_model_is_far_bigger(tmp_path):
    """Scene 141 as the scenario gives it ([behaviour] blackboard = "auto", the default): the variables' model
    (about 900 tree states, 3,000 guarded steps) against the product's (77 states): the product, every entry
    enumerated, the same verdict as both forced modes."""
    from voxcegar.core.behaviour import compile as C
    path = write(tmp_path, SCENE_141, SCENE_141_CELL)
    sc = load_scenario(path)
    auto, product = sc.behaviour, compile_behaviour(sc.behaviour_spec, symbolic=False)
    assert not auto.graph.variables and not auto.graph.guards and len(auto.enumerated) == 6
    assert auto.n_states == product.n_states
    assert C.PRODUCT_MIN_SIZE > 1000   # small trees keep their variables whatever the product's size
    _, o = verify(path, "explicit", None)
    assert o.verdict.value == "safe", o.reason
