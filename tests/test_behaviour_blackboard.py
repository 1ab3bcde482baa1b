"""The blackboard as the model's state variables (issue 12: "blackboard variables ... become state variables of
the model, so the model checker, not a pre-pass, explores them").

Three independent checks: (1) the compiled behaviour (tree states x the variables, stepped by guards and
updates) has exactly the executions of the explicit product, where the compiler enumerates the values; (2) the
model's encoding of guards and updates (core.encode.transitions, evaluated by the IR's reference evaluator) takes
exactly the steps ``PoseGraph.moves`` allows, from every valuation; (3) every backend checks such a model with
the same verdict and length.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

import bt_random
from test_behaviour_compile import N, executions, spec
from voxcegar.core.behaviour.compile import SYMBOLIC_VALUES, compile_behaviour
from voxcegar.core.encode import transitions
from voxcegar.core.model import Const, Model, evaluate
from voxcegar.core.motion import PoseGraph

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def toggling_flag():
    """A flag flipped every cycle decides which of two motions runs; the robot shuttles home -> A or -> C."""
    return N("Sequence", N("Script", code="f := false"),
             N("Repeat", N("Sequence", N("Script", code="f := !f"),
                           N("IfThenElse", N("ScriptCondition", code="f"),
                             N("MoveL", name="to_a", target="A"), N("MoveL", name="to_c", target="C")),
                           N("MoveL", name="back", target="home")),
               num_cycles="-1"))


def test_a_flag_is_one_variable_and_the_tree_states_leave_its_value_out():
    sym, exp = compile_behaviour(spec(toggling_flag())), compile_behaviour(spec(toggling_flag()), symbolic=False)
    # f: false, true, and "not set" (before the first Script)
    assert sym.graph.variables == {"bb0": 3}
    assert sym.entries["bb0"][0] == "f" and sorted(sym.entries["bb0"][1]) == [False, True]
    assert sym.graph.initial == {"bb0": 2}
    assert not exp.graph.variables
    assert executions(sym, 40) == executions(exp, 40)
    # the explicit product keeps home -> A and home -> C apart by f's value; the tree states here do not, but
    # reach A and C only where f allows (guards), so the poses are the same and the states no more
    assert sym.n_states <= exp.n_states
    assert {tuple(p) for p in sym.graph.positions.round(9)} == {tuple(p) for p in exp.graph.positions.round(9)}


def test_a_counter_bounded_only_by_a_retry_is_enumerated_with_the_tree_state():
    # n += 1 on every attempt: alone, n could grow without end; the Retry's count (tree state) bounds it
    tree = N("Sequence", N("Script", code="n := 0"),
             N("RetryUntilSuccessful", N("Sequence", N("Script", code="n += 1"), N("C")), num_attempts="3"),
             N("ScriptCondition", code="n == 1"))
    cb = compile_behaviour(spec(tree, {"C": "any"}))
    assert "n" not in {name for name, _ in cb.entries.values()}
    assert cb.enumerated == ["n"]
    product = compile_behaviour(spec(tree, {"C": "any"}), symbolic=False)
    assert executions(cb, 12) == executions(product, 12)
    # its only entry enumerated: the explicit product itself, found after n passed SYMBOLIC_VALUES values
    assert cb.n_states == product.n_states and not cb.graph.variables and SYMBOLIC_VALUES < 100


@pytest.mark.parametrize("block", range(4))
def test_random_trees_as_variables_have_the_explicit_products_executions(block, tmp_path):
    checked = with_variables = 0
    for seed in range(100 * block, 100 * (block + 1)):
        case = bt_random.random_case(seed, depth=4, max_nodes=20)
        folder = tmp_path / str(seed)
        folder.mkdir()
        s = case.spec(folder)
        try:
            exp = compile_behaviour(s, symbolic=False, max_states=3000)
        except Exception:   # refused trees are compared by the reference tests
            continue
        sym = compile_behaviour(s)
        assert executions(sym, 10) == executions(exp, 10), f"seed {seed}\n{case.files}"
        checked += 1
        with_variables += bool(sym.graph.variables)
    assert checked >= 60 and with_variables >= 10, (checked, with_variables)


def model_of(graph: PoseGraph) -> Model:
    state, init, nxt, defines, inputs = transitions(graph)
    return Model("behaviour", state, inputs, defines, init, nxt, {"ok": Const(True)}).validate()


def ir_steps(model: Model, g: PoseGraph) -> dict[tuple[int, tuple], set[tuple[int, tuple]]]:
    """(pose, values) -> the (pose, values) after one step of the model, over every input, for every pose and
    valuation at once (the reference evaluator broadcasts numpy arrays)."""
    names = sorted(g.variables)
    grid = np.array(list(itertools.product(range(g.n_poses), *[range(g.variables[x]) for x in names])))
    env = {"pose": grid[:, 0], **{x: grid[:, 1 + i] for i, x in enumerate(names)}}
    out: dict[tuple[int, tuple], set[tuple[int, tuple]]] = {}
    for br in range(model.inputs["br"].span()[1] + 1):
        nxt = {x: np.broadcast_to(evaluate(model.next[x][0], {**env, "br": np.int64(br)}, model), len(grid))
               for x in ["pose", *names]}
        for r, row in enumerate(grid):
            src = (int(row[0]), tuple((x, int(v)) for x, v in zip(names, row[1:], strict=True)))
            out.setdefault(src, set()).add((int(nxt["pose"][r]), tuple((x, int(nxt[x][r])) for x in names)))
    return out


def test_the_models_encoding_takes_exactly_the_steps_the_guards_allow(tmp_path):
    graphs = [compile_behaviour(spec(toggling_flag())).graph]
    for seed in range(200):
        folder = tmp_path / str(seed)
        folder.mkdir()
        try:
            g = compile_behaviour(bt_random.random_case(seed, depth=4, max_nodes=20).spec(folder)).graph
        except Exception:
            continue
        if g.variables and g.guards:
            graphs.append(g)
        if len(graphs) >= 12:
            break
    assert len(graphs) >= 8
    # motion refinement cuts steps; guards and updates stay with the step's first piece
    cut = graphs[0].copy()
    cut.resample({e: 2 for e in cut.edges()[:6]})
    graphs.append(cut)
    for g in graphs:
        got = ir_steps(model_of(g), g)
        for (p, values), steps in got.items():
            want = {(q, tuple(sorted(new.items()))) for _, q, new in g.moves(p, dict(values))}
            if want:   # a valuation no tick allows is one no execution reaches (tested above)
                assert steps == want, (p, values)


@pytest.mark.parametrize("name", ["collision", "interrupted"])
def test_the_examples_goal_is_a_model_variable(name):
    # so tests/test_bt_examples.py, where every backend agrees with explicit on these, checks guarded models
    from voxcegar.core.scenario import load_scenario
    b = load_scenario(EXAMPLES / "pick_and_place_bt" / f"{name}.toml").behaviour
    # one value each (the tree sets goal to one target): updates from "not set", no guards to test
    assert "goal" in {entry for entry, _ in b.entries.values()} and b.graph.updates


GUARDED_XML = """\
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
      <Script code="f := {first}"/>
      <Repeat num_cycles="2">
        <Sequence>
          <MoveL name="back" target="a"/>
          <IfThenElse>
            <ScriptCondition code="f"/>
            <MoveL name="into_block" target="block"/>
            <MoveL name="clear" target="b"/>
          </IfThenElse>
          <Script code="f := {second}"/>
        </Sequence>
      </Repeat>
      <Script code="f := {after}"/>
      <MoveL name="last" target="b"/>
    </Sequence>
  </BehaviorTree>
</root>
"""

GUARDED_TOML = """\
name = "a flag decides"
[environment]
boxes = [{min = [0.2, 0.2, 0.2], max = [0.4, 0.4, 0.4], name = "block"}]
bounds = {min = [0.0, 0.0, 0.0], size = 1.6}
resolution = 32
[robot]
radius = 0.04
[motion]
step = 0.05
[behaviour]
tree = "task.xml"
start = "b"
[behaviour.motions]
MoveL = { port = "target", path = "linear" }
[targets]
a = [0.8, 0.8, 0.8]
b = [1.2, 0.8, 0.8]
block = [0.3, 0.3, 0.3]
"""


@pytest.mark.parametrize("backend", ["explicit", "nusmv", "bmc"])
@pytest.mark.parametrize("first, second, after, want", [("false", "false", "true", "safe"),
                                                        ("false", "true", "false", "unsafe"),
                                                        ("true", "false", "false", "unsafe")])
def test_the_flags_value_decides_the_verdict_on_every_backend(tmp_path, backend, first, second, after, want):
    """f over the run: set first, then at the end of each of the two cycles, then after them; it is read a
    motion after it is written. The tree state before the IfThenElse does not know f, and f takes both values
    somewhere, so the motion into the block is compiled in every case; only the checker, exploring f, can tell that when f is true only after the cycles
    the block is never reached (SAFE, with its poses in the model)."""
    from conftest import require_backend
    from voxcegar.core.scenario import load_scenario
    from workflow import verify
    cls = require_backend(backend)
    (tmp_path / "task.xml").write_text(GUARDED_XML.format(first=first, second=second, after=after))
    f = tmp_path / "s.toml"
    f.write_text(GUARDED_TOML)
    b = load_scenario(f).behaviour
    into = [i for i, n in enumerate(b.graph.segment_names) if "into_block" in n]
    assert into and (b.graph.segment_of == into[0]).any(), "the motion into the block is in the model"
    assert [name for name, _ in b.entries.values()] == ["f"] and b.graph.guards
    o = verify(f, base=2, max_res=32, backend=backend)
    ref = verify(f, base=2, max_res=32)
    assert o.verdict.value == ref.verdict.value == want, o.reason
    if want == "unsafe":
        assert o.counterexample.real
        if "shortest" in cls.capabilities:
            assert o.counterexample.length == ref.counterexample.length
        events = b.behaviour_of(o.counterexample.poses.tolist(), o.counterexample.values)
        # the tick that started the motion into the block saw f true
        start = next(e for e in events if e["node"].endswith("into_block"))
        assert start["blackboard"] == {"f": True}


def test_the_compiled_graph_does_not_depend_on_string_hashing(tmp_path):
    """Python salts str hashes per process: sets of entry names must not order the exploration, or the pose ids
    (and so which of equally short counterexamples a backend reports) would change from run to run."""
    import os
    import subprocess
    import sys
    code = f"""
import hashlib, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
import bt_random
from pathlib import Path
from voxcegar.core.behaviour.compile import compile_behaviour
h = hashlib.sha256()
for seed in range(40):
    d = Path({str(tmp_path)!r}) / f"{{seed}}-{{sys.argv[1]}}"
    d.mkdir()
    try:
        g = compile_behaviour(bt_random.random_case(seed, depth=4, max_nodes=20).spec(d)).graph
    except Exception as e:
        h.update(type(e).__name__.encode())
        continue
    h.update(repr((g.successors, sorted(g.guards.items()), sorted(g.updates.items()), g.variables,
                   g.initial, g.positions.round(9).tolist())).encode())
print(h.hexdigest())
"""
    digests = set()
    for salt in ("1", "2", "3"):
        env = {**os.environ, "PYTHONHASHSEED": salt}
        out = subprocess.run([sys.executable, "-c", code, salt], env=env, capture_output=True, text=True,
                             timeout=300, check=True)
        digests.add(out.stdout.strip())
    assert len(digests) == 1


@pytest.mark.parametrize("first, second, after, reached", [("false", "false", "true", False),
                                                           ("false", "true", "false", True)])
def test_the_report_draws_only_the_steps_a_run_takes(tmp_path, first, second, after, reached):
    # the motion into the block is compiled either way; a run takes it only when f is true at the IfThenElse
    from voxcegar.core.scenario import load_scenario
    (tmp_path / "task.xml").write_text(GUARDED_XML.format(first=first, second=second, after=after))
    f = tmp_path / "s.toml"
    f.write_text(GUARDED_TOML)
    g = load_scenario(f).behaviour.graph
    into = next(i for i, n in enumerate(g.segment_names) if "into_block" in n)
    steps = g.reachable_steps()
    assert steps is not None and steps <= set(g.edges())
    assert any(g.segment_of[q] == into for _, q in g.edges())
    assert any(g.segment_of[q] == into for _, q in steps) is reached
    assert (len(g.segment_lines()[into]) > 0) is reached
