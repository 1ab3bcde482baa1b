"""Tree scenarios ([behaviour] tree, [behaviour.motions], [behaviour.outcomes], [targets]): what the keys become,
and one-line errors naming the scenario file and key (ScenarioError) or the XML file and line (BehaviourError)."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from voxcegar.core.behaviour.spec import BehaviourSpec, MotionType
from voxcegar.core.behaviour.tree import BehaviourError
from voxcegar.core.errors import InputError
from voxcegar.core.scenario import ScenarioError, load_scenario
from voxcegar.core.result import Verdict

XML = """\
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
      <MoveL target="a"/>
      <Fallback>
        <IsClear/>
        <MoveL name="detour" target="{via}"/>
      </Fallback>
      <MoveL target="b"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Other">
    <MoveL target="b"/>
  </BehaviorTree>
</root>
"""

TOML = """\
name = "tree"
[environment]
boxes = [{min = [0.0, 0.0, 0.0], max = [0.2, 0.2, 0.2], name = "block"}]
bounds = {min = [0.0, 0.0, 0.0], size = 1.6}
resolution = 16
[robot]
radius = 0.04
[motion]
step = 0.1
[behaviour]
tree = "task.xml"
start = "a"
[behaviour.motions]
MoveL = { port = "target", path = "linear" }
[behaviour.outcomes]
IsClear = "any"
[targets]
a = [0.8, 0.8, 0.8]
b = [1.2, 0.8, 0.8]
"""


def scenario(tmp_path, toml=TOML, xml=XML, replace=()):
    for old, new in replace:
        assert old in toml or old in xml, old
        toml, xml = toml.replace(old, new), xml.replace(old, new)
    (tmp_path / "task.xml").write_text(xml)
    f = tmp_path / "s.toml"
    f.write_text(textwrap.dedent(toml))
    return f


def test_keys_become_the_spec(tmp_path):
    s = load_scenario(scenario(tmp_path, replace=[('target="{via}"', 'target="b"')]))
    spec = s.behaviour_spec
    assert isinstance(spec, BehaviourSpec)
    assert spec.motions == {"MoveL": MotionType("target", "linear")}
    assert spec.outcomes == {"IsClear": "any"}
    assert spec.start == "a" and spec.step == 0.1 and spec.motion_failure == "never"
    assert set(spec.targets) == {"a", "b"}
    np.testing.assert_array_equal(spec.targets["b"], [1.2, 0.8, 0.8])
    assert spec.tree.path == "Main/Sequence"  # main_tree_to_execute
    assert spec.sample is None and spec.point is None  # the gripper: straight lines
    # the scenario carries the compiled tree; there are no segments
    assert s.behaviour is not None and s.segments == [] and s.start == "a"
    g = s.behaviour.graph
    # the robot starts at a; it reaches b (the detour also goes to b here), 0.4 m at a 0.1 m step
    np.testing.assert_allclose(g.positions[g.start], [0.8, 0.8, 0.8])
    assert any(np.allclose(p, [1.2, 0.8, 0.8]) for p in g.positions)
    assert g.max_spacing() <= 0.1 + 1e-12


def test_main_and_motion_failure(tmp_path):
    s = load_scenario(scenario(tmp_path, replace=[('start = "a"', 'start = "a"\nmain = "Other"\n'
                                                   'motion_failure = "anywhere"')]))
    assert s.behaviour_spec.tree.path == "Other/MoveL"
    assert s.behaviour_spec.motion_failure == "anywhere"
    assert s.behaviour_spec.blackboard == "auto"
    e = load_scenario(scenario(tmp_path, replace=[('start = "a"', 'start = "a"\nmain = "Other"\n'
                                                   'blackboard = "enumerated"')]))
    assert e.behaviour_spec.blackboard == "enumerated"


def test_the_segment_form_is_unchanged(tmp_path):
    f = tmp_path / "seg.toml"
    f.write_text(TOML.split("[behaviour]")[0] + '[[motion.segment]]\nname = "s"\nwaypoints = [[0.8, 0.8, 0.8], '
                 '[1.2, 0.8, 0.8]]\n[behaviour]\nstart = "s"\nnext = {}\n')
    s = load_scenario(f)
    assert s.behaviour is None and [x.name for x in s.segments] == ["s"]


@pytest.mark.parametrize("replace, key, message", [
    ([('tree = "task.xml"', 'tree = "nope.xml"')], "behaviour.tree = 'nope.xml'", "no such file"),
    ([('tree = "task.xml"', 'tree = 3')], "behaviour.tree = 3", "must be a string"),
    ([('start = "a"', 'start = "c"')], "behaviour.start = 'c'", "names no target (targets: a, b)"),
    ([('start = "a"\n', '')], "behaviour.start", "missing (required)"),
    ([('start = "a"', 'start = "a"\nnext = {}')], "behaviour.next = {}", "unknown key"),
    ([('start = "a"', 'start = "a"\nmotion_failure = "sometimes"')], "behaviour.motion_failure = 'sometimes'",
     "must be one of never, anywhere"),
    ([('start = "a"', 'start = "a"\nblackboard = "symbolic"')], "behaviour.blackboard = 'symbolic'",
     "must be one of auto, variables, enumerated"),
    ([('path = "linear"', 'path = "curved"')], "behaviour.motions.MoveL.path = 'curved'",
     "must be one of linear, joint"),
    ([('path = "linear"', 'path = "joint"')], "behaviour.motions.MoveL.path = 'joint'", "needs an arm"),
    ([('{ port = "target", path = "linear" }', '{ path = "linear" }')], "behaviour.motions.MoveL.port",
     "missing (required)"),
    ([('{ port = "target", path = "linear" }', '{ port = "target", speed = 1 }')],
     "behaviour.motions.MoveL.speed = 1", "unknown key"),
    ([('IsClear = "any"', 'IsClear = "maybe"')], "behaviour.outcomes.IsClear = 'maybe'",
     "must be one of success, failure, any"),
    ([('IsClear = "any"', 'IsClear = true')], "behaviour.outcomes.IsClear = True", "must be a string"),
    ([('IsClear = "any"', 'IsClear = "any"\nMoveL = "success"')], "behaviour.outcomes.MoveL = 'success'",
     "also in [behaviour.motions]"),
    ([('IsClear = "any"', 'IsClear = "any"\nSequence = "success"')], "behaviour.outcomes.Sequence = 'success'",
     "is a built-in node"),
    ([('b = [1.2, 0.8, 0.8]', 'b = [1.2, 0.8]')], "targets.b = [1.2, 0.8]", "needs 3 coordinates"),
    ([('b = [1.2, 0.8, 0.8]', 'b = {joints = [0.0, 1.0]}')], "targets.b = {'joints': [0.0, 1.0]}",
     "joint targets need an arm"),
    ([('b = [1.2, 0.8, 0.8]', 'b = [1.2, 0.8, nan]')], "targets.b[2] = nan", "must be finite"),
    ([('[targets]\na = [0.8, 0.8, 0.8]\nb = [1.2, 0.8, 0.8]\n', '')], "targets", "missing (required"),
    ([('step = 0.1', 'step = 0.1\n[[motion.segment]]\nname = "s"\nwaypoints = [[0, 0, 0], [1, 1, 1]]')],
     "motion.segment", "not used with [behaviour] tree"),
    ([('step = 0.1\n', '')], "motion.step", "missing (required)"),
])
def test_scenario_errors_name_file_key_and_value(tmp_path, replace, key, message):
    f = scenario(tmp_path, replace=replace)
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    text = str(e.value)
    assert text.startswith(f"{f}: {key}"), text
    assert message in text and "\n" not in text


def test_targets_without_a_tree(tmp_path):
    f = tmp_path / "seg.toml"
    f.write_text(TOML.split("[behaviour]")[0] + '[[motion.segment]]\nname = "s"\nwaypoints = [[0.8, 0.8, 0.8], '
                 '[1.2, 0.8, 0.8]]\n[targets]\na = [0.8, 0.8, 0.8]\n')
    with pytest.raises(ScenarioError, match=r"seg.toml: targets = .*targets are for a behaviour tree"):
        load_scenario(f)


@pytest.mark.parametrize("replace, line, message", [
    # IsClear listed nowhere: the XML file and the node's line
    ([('IsClear = "any"', 'Other = "any"')], 6, "node type 'IsClear' (Main/Sequence/Fallback/IsClear) is neither "
     "built in nor listed in [behaviour.motions] or [behaviour.outcomes]"),
    ([('<MoveL target="b"/>\n    </Sequence>', '<MoveL/>\n    </Sequence>')], 9,
     "MoveL 'Main/Sequence/MoveL[2]' needs the port 'target'"),
    ([('BTCPP_format="4"', 'BTCPP_format="3"')], 1, "needs BTCPP_format=\"4\""),
    # the compiler's: a target that names no target, a read of an unset entry (via is never set)
    ([('target="a"', 'target="nowhere"')], 4, "nowhere"),
    ([], 7, "via"),
])
def test_tree_errors_name_the_xml_file_and_line(tmp_path, replace, line, message):
    f = scenario(tmp_path, replace=replace)
    with pytest.raises(BehaviourError) as e:
        load_scenario(f)
    assert isinstance(e.value, InputError)  # exit 3
    text = str(e.value)
    assert text.startswith(f"{tmp_path / 'task.xml'}:{line}: "), text
    assert message in text and "\n" not in text


def test_cli_exit_code_3_one_line(tmp_path):
    from conftest import cli
    f = scenario(tmp_path, replace=[('IsClear = "any"', 'Other = "any"')])
    r = cli("verify", str(f))
    assert r.returncode == 3
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "task.xml:6:" in lines[0] and "Traceback" not in r.stderr


ARM_XML = """\
<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence>
      <MoveJ target="pick_above"/>
      <MoveJ target="pick"/>
      <MoveJ target="pick_above"/>
    </Sequence>
  </BehaviorTree>
</root>
"""
UR5 = "examples/ur5_cell"
JOINTS = {"home": [-0.31714, -1.78975, 2.35988, -2.14092, -1.5708, 0.0],
          "pick_above": [-0.24499, -1.06862, 1.57249, -2.07467, -1.5708, 0.0],
          "pick": [-0.24499, -0.94105, 1.64987, -2.27962, -1.5708, 0.0]}


def arm_scenario(tmp_path, motion_form):
    from conftest import EXAMPLES
    head = textwrap.dedent(f"""\
        name = "ur5"
        [environment]
        binvox = "{EXAMPLES / 'pick_and_place' / 'cell.binvox'}"
        [robot]
        urdf = "{EXAMPLES / 'ur5_cell' / 'ur5.urdf'}"
        mount = {{ translate = [0.8, 1.35, 0.79], rotate = [0.0, 0.0, -1.5708] }}
        ignore_links = ["base_link"]
        [motion]
        step = 0.01
        """)
    (tmp_path / "task.xml").write_text(ARM_XML)
    f = tmp_path / f"{motion_form}.toml"
    if motion_form == "tree":
        body = ('[behaviour]\ntree = "task.xml"\nstart = "home"\n[behaviour.motions]\nMoveJ = { port = "target" }\n'
                "[targets]\n" + "".join(f"{k} = {{ joints = {v} }}\n" for k, v in JOINTS.items()))
    else:
        w = [JOINTS[k] for k in ("home", "pick_above", "pick", "pick_above")]
        body = f'[[motion.segment]]\nname = "cycle"\njoints = {w}\n'
    f.write_text(head + body)
    return f


def test_an_arm_tree_moves_in_joint_space(tmp_path):
    from conftest import need
    need("yourdfpy")
    s = load_scenario(arm_scenario(tmp_path, "tree"))
    spec = s.behaviour_spec
    assert spec.motions["MoveJ"].path == "joint"  # the default for an arm
    assert spec.sample is not None and spec.point is not None
    g = s.behaviour.graph
    assert g.joints is not None and g.joints.shape[1] == 6
    np.testing.assert_allclose(g.joints[g.start], JOINTS["home"])
    assert any(np.allclose(q, JOINTS["pick"]) for q in g.joints)


@pytest.mark.parametrize("replace, key, message", [
    ([("home = { joints = ", "home = "), ("0.0] }\npick_above", "0.0]\npick_above")], "targets.home",
     "an arm's target is {joints = [...]}"),
    ([('MoveJ = { port = "target" }', 'MoveJ = { port = "target", path = "linear" }')],
     "behaviour.motions.MoveJ.path = 'linear'", "inverse kinematics"),
    ([("pick = { joints = [-0.24499, -0.94105, 1.64987, -2.27962, -1.5708, 0.0] }",
       "pick = { joints = [0.0, 0.0] }")], "targets.pick.joints = [0.0, 0.0]", "needs 6 values"),
])
def test_arm_target_errors(tmp_path, replace, key, message):
    from conftest import need
    need("yourdfpy")
    f = arm_scenario(tmp_path, "tree")
    text = f.read_text()
    for old, new in replace:
        assert old in text, old
        text = text.replace(old, new)
    f.write_text(text)
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert str(e.value).startswith(f"{f}: {key}") and message in str(e.value), str(e.value)


@pytest.mark.parametrize("max_res", [4, 8])
def test_an_arm_tree_and_its_segment_give_the_same_answer(tmp_path, max_res):
    """The tree moves home -> pick_above -> pick -> pick_above; the one segment through the same joint waypoints
    is the same motion: the same verdict, and at Max 4 (the coarse cell reaches the forearm) the same contact."""
    from conftest import need
    from workflow import verify
    need("yourdfpy")
    t = verify(arm_scenario(tmp_path, "tree"), base=max_res, max_res=max_res)
    s = verify(arm_scenario(tmp_path, "segment"), base=max_res, max_res=max_res)
    assert t.verdict is s.verdict
    assert t.verdict is (Verdict.UNSAFE if max_res == 4 else Verdict.SAFE)
    if t.verdict is Verdict.UNSAFE:
        assert t.contact.voxel == s.contact.voxel and t.contact.part == s.contact.part
        np.testing.assert_allclose(t.contact.config, s.contact.config, atol=1e-9)


def test_listed_types_the_tree_never_uses_are_warned(tmp_path):
    s = load_scenario(scenario(tmp_path, replace=[('target="{via}"', 'target="b"'),
                                                  ('IsClear = "any"', 'IsClear = "any"\nIsClar = "failure"')]))
    assert s.warnings == ["behaviour.outcomes.IsClar: no node of this type in the tree"]
    s = load_scenario(scenario(tmp_path, replace=[('target="{via}"', 'target="b"')]))
    assert s.warnings == []


def test_tree_keys_without_a_tree(tmp_path):
    f = tmp_path / "seg.toml"
    f.write_text(TOML.split("[behaviour]")[0] + '[[motion.segment]]\nname = "s"\nwaypoints = [[0.8, 0.8, 0.8], '
                 '[1.2, 0.8, 0.8]]\n[behaviour]\nstart = "s"\n[behaviour.outcomes]\nIsClear = "any"\n')
    with pytest.raises(ScenarioError, match=r"seg.toml: behaviour.outcomes = \{'IsClear': 'any'\}: only used with a "
                                            r"behaviour tree: add behaviour.tree"):
        load_scenario(f)


def test_a_run_through_motion_refinement_keeps_its_ticks(tmp_path):
    """The first motion grazes a shelf (3 cm under it at a 0.1 m step: motion refinement adds poses), the second
    drives into a post. The JSON behaviour skips the added poses: 12 RUNNING ticks of 'pass' (1.2 m at 0.1 m), the
    tick at b where it succeeds and 'hit' starts, then 'hit' until the post (y 1.2 minus the voxel and radius)."""
    from conftest import cli
    (tmp_path / "t.xml").write_text('<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence>'
                                    '<MoveL name="pass" target="b"/><MoveL name="hit" target="c"/>'
                                    '</Sequence></BehaviorTree></root>')
    f = tmp_path / "s.toml"
    f.write_text(TOML.replace('boxes = [{min = [0.0, 0.0, 0.0], max = [0.2, 0.2, 0.2], name = "block"}]',
                              'boxes = [{min = [0.6, 0.7, 0.87], max = [1.0, 0.9, 1.0], name = "shelf"}, '
                              '{min = [1.3, 1.2, 0.7], max = [1.5, 1.4, 0.9], name = "post"}]')
                 .replace("resolution = 16", "resolution = 64").replace('"task.xml"', '"t.xml"')
                 .replace('IsClear = "any"', "").replace("a = [0.8, 0.8, 0.8]\nb = [1.2, 0.8, 0.8]",
                                                         "a = [0.2, 0.8, 0.8]\nb = [1.4, 0.8, 0.8]\nc = [1.4, 1.5, 0.8]"))
    j = tmp_path / "r.json"
    r = cli("verify", str(f), "--json", str(j), "--quiet")
    assert r.returncode == 1, r.stderr
    rep = json.loads(j.read_text())
    assert rep["motion_refinements"] >= 1 and rep["poses_refined"] > rep["poses"]
    c = rep["counterexample"]
    ev = [(e["node"].rsplit("/", 1)[-1], e["status"]) for e in c["behaviour"]]
    assert ev == [("pass", "RUNNING")] * 12 + [("pass", "SUCCESS")] + [("hit", "RUNNING")] * 4
    compiled_ids = [s["pose"] for s in c["steps"] if s["pose"] < rep["poses"]]
    assert any(s["pose"] >= rep["poses"] for s in c["steps"])  # the run passes added poses
    ticks = compiled_ids[:-1]  # each event names the state its tick left; the tick at b has two events
    assert [e["pose"] for e in c["behaviour"]] == ticks[:12] + [ticks[12]] * 2 + ticks[13:]
    k = c["contact"]
    assert k["obstacle"] == "post" and k["motion"] == "M/Sequence/hit"
    # the post's voxel row starts at y = 1.175 (64 voxels of 25 mm): the sphere centre is 40 mm before it
    assert k["position"] == pytest.approx([1.4, 1.135, 0.8], abs=1e-9)
    assert k["motion_distance"] == pytest.approx(0.335, abs=1e-9)


PAYLOAD = ('[[robot.attach]]\nlink = "tool0"\nname = "long part"\nsegments = [{segments}]\n'
           'boxes = [{{ min = [-0.02, -0.02, 0.0], max = [0.02, 0.02, 0.30] }}]\n')


def payload_scenarios(tmp_path, carried: str) -> tuple:
    """The arm tree (home -> pick_above -> pick -> pick_above) and the same waypoints as two segments, "down"
    and "up", with a 30 cm part on tool0 carried on ``carried`` ("down" or "up": the tree's first two motions
    or its last)."""
    tree, segs = arm_scenario(tmp_path, "tree"), tmp_path / "segments.toml"
    t = tree.read_text()
    names = ('"Main/Sequence/MoveJ[1]", "Main/Sequence/MoveJ[2]"' if carried == "down"
             else '"Main/Sequence/MoveJ[3](target=pick_above)"')
    tree.write_text(t.replace("[motion]", PAYLOAD.format(segments=names) + "[motion]"))
    head = t[:t.index("[behaviour]")]
    w = {k: JOINTS[k] for k in JOINTS}
    segs.write_text(head.replace("[motion]", PAYLOAD.format(segments=f'"{carried}"') + "[motion]")
                    + f'[[motion.segment]]\nname = "down"\njoints = {[w["home"], w["pick_above"], w["pick"]]}\n'
                    + f'[[motion.segment]]\nname = "up"\njoints = {[w["pick"], w["pick_above"]]}\n')
    return tree, segs


@pytest.mark.parametrize("carried", ["down", "up"])
def test_a_tree_carries_a_payload_on_the_motions_it_names(tmp_path, carried):
    """A payload on a tree's motions (by node path, or node and target) is where the same payload on the same
    motions as segments is: the same verdict, and the same first contact, by the part, on the same motion."""
    from conftest import need
    need("yourdfpy")
    from voxcegar.backends.explicit import ExplicitBackend
    from voxcegar.core.loop import problem_from
    from voxcegar.core.loop import run as run_loop
    from voxcegar.core.plugins import encodings, refiners
    tree, segs = payload_scenarios(tmp_path, carried)
    out = []
    for f in (tree, segs):
        sc = load_scenario(f)
        prob = problem_from(sc, 32, source=str(f))
        out.append(run_loop(prob, ExplicitBackend(), refiners()["all-at-pose"](), encodings()["touched"](), 4,
                            timeout=300))
    a, b = out
    assert a.verdict is b.verdict, (a.reason, b.reason)
    if a.verdict is Verdict.UNSAFE:
        ca, cb = a.contact, b.contact
        assert ca.part == cb.part == "long part" and ca.voxel == cb.voxel
        np.testing.assert_allclose(ca.config, cb.config, atol=1e-9)
        # the tree's motion is the segment's: "up" is the tree's last MoveJ
        ga, cexa = a.counterexample.graph, a.counterexample
        seg_a = ga.segment_names[ga.segment_of[cexa.poses[ca.step]]]
        gb, cexb = b.counterexample.graph, b.counterexample
        seg_b = gb.segment_names[gb.segment_of[cexb.poses[cb.step]]]
        assert ("MoveJ[3]" in seg_a) == (seg_b == "up") == (carried == "up"), (seg_a, seg_b)


def test_a_tree_payload_naming_no_motion_is_one_line(tmp_path):
    tree, _ = payload_scenarios(tmp_path, "up")
    tree.write_text(tree.read_text().replace("MoveJ[3](target=pick_above)", "MoveJ[9]"))
    with pytest.raises(InputError, match=r"robot\.attach\[0\]\.segments\[0\].*names no segment \(segments: 'start'"):
        load_scenario(tree)
