"""The XML front end (core/behaviour/xml.py) on the files in tests/fixtures/bt/: includes, SubTree expansion and
blackboard renaming as BehaviorTree.CPP v4's xml_parsing.cpp defines them, and one-line errors with file:line."""

from __future__ import annotations

from pathlib import Path

import pytest

from voxcegar.core.behaviour.script import parse_script
from voxcegar.core.behaviour.tree import BehaviourError
from voxcegar.core.behaviour.xml import load_tree

BT = Path(__file__).parent / "fixtures" / "bt"


def nodes(root):
    return {n.path: n for n in root.walk()}


@pytest.fixture(scope="module")
def main_tree():
    return nodes(load_tree(BT / "good" / "main.xml"))


def test_paths_kinds_and_long_form(main_tree):
    t = main_tree
    assert t["MainTree/Sequence"].kind == "Sequence"
    # <Condition ID="IsHumanNear" name="human"/> is the node type IsHumanNear named human
    human = t["MainTree/Sequence/Fallback/human"]
    assert (human.kind, human.name, human.attrs) == ("IsHumanNear", "human", {})
    assert t["MainTree/Sequence/Fallback/MoveL"].kind == "MoveL"
    # siblings sharing a name get [1], [2] in document order
    assert t["MainTree/Sequence/MoveL[1]"].attrs == {"target": "home"}
    assert t["MainTree/Sequence/MoveL[2]"].line == 14
    assert all(p == n.path for p, n in t.items())


def test_subtree_is_a_pass_through_with_one_child(main_tree):
    pick = main_tree["MainTree/Sequence/PickPart"]
    assert (pick.kind, pick.name) == ("SubTree", "PickPart")
    assert len(pick.children) == 1
    root = pick.children[0]
    assert root.path == "MainTree/Sequence/PickPart/Sequence"
    # the subtree's nodes keep the file and line they are written at
    assert root.file.endswith("sub/pick.xml") and root.line == 4
    assert main_tree["MainTree/Sequence/Pick"].children[0].kind == "Sequence"


def test_remapped_and_private_names(main_tree):
    t = main_tree
    # target="{goal}": the subtree's target is the main tree's goal
    assert t["MainTree/Sequence/PickPart/Sequence/MoveL"].attrs == {"target": "{goal}"}
    # count="{tries}" remapped; speed: the TreeNodesModel default "2", a private literal
    assert t["MainTree/Sequence/PickPart/Sequence/ScriptCondition"].attrs["code"] == \
        "tries < 5 && PickPart.speed == 2"
    assert t["MainTree/Sequence/PickPart"].attrs["_init"] == "PickPart.speed := 2"
    # the condition on the SubTree element runs on the parent's blackboard
    assert t["MainTree/Sequence/PickPart"].attrs["_skipIf"] == "tries > 2"
    # SetBlackboard's output_key is a bare name: the subtree's own entry
    sb = t["MainTree/Sequence/PickPart/Sequence/SetBlackboard"].attrs
    assert sb == {"output_key": "PickPart.done", "value": "{goal}"}


def test_the_second_instance_gets_its_own_entries(main_tree):
    t = main_tree
    # target="{=}" is the parent's target; count="3" a literal; no name: the ID names it
    pick = t["MainTree/Sequence/Pick"]
    assert pick.attrs["_init"] == "Pick.count := 3; Pick.speed := 2"
    assert t["MainTree/Sequence/Pick/Sequence/MoveL"].attrs == {"target": "{target}"}
    assert t["MainTree/Sequence/Pick/Sequence/SetBlackboard"].attrs["output_key"] == "Pick.done"
    # the _init script runs and sets the private entries
    _, bb = parse_script(pick.attrs["_init"], pick.file, pick.line).run({})
    assert bb == {"Pick.count": 3, "Pick.speed": 2}


def test_autoremap_private_and_root_names(main_tree):
    t = main_tree
    base = "MainTree/Sequence/PickPart/Sequence/Grasp/RetryUntilSuccessful/Sequence"
    # inside Grasp (_autoremap="true" under PickPart): attempts is PickPart's attempts, _local stays private
    # (BehaviorTree.CPP never autoremaps a name starting with '_'), @grasped is the root's grasped
    assert t[f"{base}/Script[1]"].attrs["code"] == \
        "PickPart.Grasp._local := 1; PickPart.attempts := PickPart.Grasp._local"
    assert t[f"{base}/Script[2]"].attrs["code"] == "grasped := true"
    assert t[f"{base}/Script[1]"].file.endswith("sub/grasp.xml")  # included from the included file's folder
    assert t["MainTree/Sequence/MoveL[2]"].attrs == {"target": "{goal}"}  # {@goal} in the main tree


def test_only_tree_without_id():
    root = load_tree(BT / "good" / "single.xml")
    assert root.path == "BehaviorTree_0/cycle"
    assert [c.path for c in root.children] == ["BehaviorTree_0/cycle/MoveL[1]", "BehaviorTree_0/cycle/MoveL[2]",
                                               "BehaviorTree_0/cycle/Inverter"]


def test_main_argument_picks_the_tree(tmp_path):
    f = tmp_path / "two.xml"
    f.write_text('<root BTCPP_format="4">\n<BehaviorTree ID="A"><AlwaysSuccess/></BehaviorTree>\n'
                 '<BehaviorTree ID="B"><AlwaysFailure/></BehaviorTree>\n</root>\n')
    assert load_tree(f, "B").kind == "AlwaysFailure"
    with pytest.raises(BehaviourError, match=r"two.xml:1: no main tree.*trees: A, B"):
        load_tree(f)
    with pytest.raises(BehaviourError, match=r"no tree 'C' \(trees: A, B\)"):
        load_tree(f, "C")


def test_attributes_that_are_not_ports_stay_as_written(tmp_path):
    f = write(tmp_path, '<BehaviorTree ID="M"><SubTree ID="S" g="{x}"/></BehaviorTree>\n'
                        '<BehaviorTree ID="S"><MoveL target="{g}" _description="{not a name}" _uid="{7}"/>'
                        '</BehaviorTree>')
    assert load_tree(f).children[0].attrs == {"target": "{x}", "_description": "{not a name}", "_uid": "{7}"}


def test_literal_ports_as_btcpp_stores_them(tmp_path):
    f = tmp_path / "lit.xml"
    f.write_text('<root BTCPP_format="4" main_tree_to_execute="M">\n'
                 '<BehaviorTree ID="M"><SubTree ID="S" a="-7" b="+7" c=" 7" d="true" e="pick"/></BehaviorTree>\n'
                 '<BehaviorTree ID="S"><AlwaysSuccess/></BehaviorTree>\n</root>\n')
    init = load_tree(f).attrs["_init"]
    # std::from_chars reads "-7" as an int, "+7" and " 7" not (strings then); true/false are bools here
    assert init == "S.a := -7; S.b := '+7'; S.c := ' 7'; S.d := true; S.e := 'pick'"
    assert parse_script(init, "lit.xml", 2).run({})[1] == {"S.a": -7, "S.b": "+7", "S.c": " 7", "S.d": True,
                                                             "S.e": "pick"}



def test_a_literal_port_under_autoremap_is_the_subtrees_own_entry(tmp_path):
    # xml_parsing.cpp recursivelyCreateSubtree sets a literal with autoremapping off, so the entry is created in
    # the subtree's storage, which Blackboard::getEntry searches first: goal is S's own, x the parent's
    f = write(tmp_path, '<BehaviorTree ID="M"><SubTree ID="S" _autoremap="true" goal="a"/></BehaviorTree>\n'
                        '<BehaviorTree ID="S"><Sequence><MoveL target="{goal}"/><MoveL target="{x}"/>'
                        '<Script code="goal := x"/></Sequence></BehaviorTree>')
    s = load_tree(f)
    assert s.attrs["_init"] == "S.goal := 'a'"
    seq = s.children[0]
    assert [c.attrs for c in seq.children] == [{"target": "{S.goal}"}, {"target": "{x}"}, {"code": "S.goal := x"}]

def test_two_subtrees_with_one_name_get_distinct_entries(tmp_path):
    f = tmp_path / "dup.xml"
    f.write_text('<root BTCPP_format="4" main_tree_to_execute="M">\n'
                 '<BehaviorTree ID="M"><Sequence><SubTree ID="S"/><SubTree ID="S"/></Sequence></BehaviorTree>\n'
                 '<BehaviorTree ID="S"><Script code="x := 1"/></BehaviorTree>\n</root>\n')
    codes = [n.attrs["code"] for n in load_tree(f).walk() if n.kind == "Script"]
    assert codes == ["S.x := 1", "S_2.x := 1"]


BAD = [
    ("wrong_format.xml", 1, "<root> needs BTCPP_format=\"4\", got '3'"),
    ("no_format.xml", 2, "<root> needs BTCPP_format=\"4\", got none"),
    ("malformed.xml", 5, "malformed XML: mismatched tag"),
    ("missing_id.xml", 5, "<Action> needs an ID"),
    ("cycle_a.xml", 3, "a cycle of includes (cycle_a.xml -> cycle_b.xml -> cycle_a.xml)"),
    ("missing_include.xml", 3, "<include path='nowhere/tree.xml'>: no such file"),
    ("two_children.xml", 2, "<BehaviorTree ID='MainTree'> must have exactly 1 child, has 2"),
    ("recursive_subtree.xml", 6, "<SubTree ID='Loop'>: the tree includes itself (MainTree -> Loop -> Loop)"),
    ("bad_script.xml", 5, "<AlwaysSuccess> _skipIf: script 'x / 2 == 0': division is outside the subset"),
]


@pytest.mark.parametrize("name, line, message", BAD)
def test_bad_files_are_one_line_with_file_and_line(name, line, message):
    with pytest.raises(BehaviourError) as e:
        load_tree(BT / "bad" / name)
    text = str(e.value)
    where = "cycle_b.xml" if name == "cycle_a.xml" else name  # the include that closes the cycle
    assert text.startswith(f"{BT / 'bad' / where}:{line}: "), text
    assert message in text
    assert "\n" not in text


def write(tmp_path, body, models=""):
    f = tmp_path / "t.xml"
    f.write_text(f'<root BTCPP_format="4" main_tree_to_execute="M">\n{body}\n{models}</root>\n')
    return f


@pytest.mark.parametrize("body, line, message", [
    ('<BehaviorTree ID="M">\n<Inverter><AlwaysSuccess/><AlwaysFailure/></Inverter>\n</BehaviorTree>',
     3, "Inverter must have exactly 1 child, has 2"),
    ('<BehaviorTree ID="M">\n<Sequence/>\n</BehaviorTree>', 3, "Sequence must have 1 or more children, has 0"),
    ('<BehaviorTree ID="M">\n<IfThenElse><AlwaysSuccess/></IfThenElse>\n</BehaviorTree>',
     3, "IfThenElse must have 2 or 3 children, has 1"),
    ('<BehaviorTree ID="M">\n<Switch2 variable="{v}" case_1="a" case_2="b"><AlwaysSuccess/></Switch2>\n'
     '</BehaviorTree>', 3, "Switch2 must have 3 children, has 1"),
    ('<BehaviorTree ID="M">\n<MoveL target="a"><AlwaysSuccess/></MoveL>\n</BehaviorTree>',
     3, "'MoveL' is not a built-in control or decorator and cannot have children"),
    ('<BehaviorTree ID="M">\n<SubTree ID="M2"/>\n</BehaviorTree>', 3, "<SubTree ID='M2'>: no tree with this ID"),
    ('<BehaviorTree ID="M">\n<LoopInt queue="1;2"><AlwaysSuccess/></LoopInt>\n</BehaviorTree>',
     3, "LoopInt is a BehaviorTree.CPP node outside the supported subset"),
    ('<BehaviorTree ID="M">\n<Script/>\n</BehaviorTree>', 3, "Script 'Script' needs the port 'code'"),
    ('<BehaviorTree ID="M">\n<Repeat name="r"><AlwaysSuccess/></Repeat>\n</BehaviorTree>',
     3, "Repeat 'r' needs the port 'num_cycles'"),
    ('<BehaviorTree ID="M">\n<MoveL ID="MoveL" target="a"/>\n</BehaviorTree>', 3, "<MoveL> takes no ID attribute"),
    ('<BehaviorTree ID="M">\n<MoveL target="{a b}"/>\n</BehaviorTree>', 3, "'a b' is not a blackboard name"),
    ('<BehaviorTree ID="M">\n<Script code="Pick.goal := 1"/>\n</BehaviorTree>', 3, "outside the subset (no dots)"),
    ('<BehaviorTree ID="M">\n<AlwaysSuccess/>\n</BehaviorTree>\n<Extra/>', 5, "unexpected <Extra> in <root>"),
    ('<BehaviorTree ID="M"><AlwaysSuccess/></BehaviorTree>\n<BehaviorTree ID="M"><AlwaysSuccess/></BehaviorTree>',
     3, "tree ID 'M' is also defined at"),
    ('<BehaviorTree ID="M">\n<SubTree ID="S" _autoremap="maybe"/>\n</BehaviorTree>\n'
     '<BehaviorTree ID="S"><AlwaysSuccess/></BehaviorTree>', 3, "_autoremap='maybe': expected true or false"),
    ('<BehaviorTree ID="M">\n<SubTree ID="S" n="40000"/>\n</BehaviorTree>\n'
     '<BehaviorTree ID="S"><AlwaysSuccess/></BehaviorTree>', 3, "port n='40000': outside -32768..32767"),
    ('<include/>\n<BehaviorTree ID="M"><AlwaysSuccess/></BehaviorTree>', 2, "<include> needs a path attribute"),
    ('<BehaviorTree ID="M">\n<SubTree ID="S" speed="0.5"/>\n</BehaviorTree>\n'
     '<BehaviorTree ID="S"><AlwaysSuccess/></BehaviorTree>', 3, "port speed='0.5': a real number, outside the subset"),
    ('<BehaviorTree ID="M">\n<SubTree ID="S" speed="-1e3"/>\n</BehaviorTree>\n'
     '<BehaviorTree ID="S"><AlwaysSuccess/></BehaviorTree>', 3, "port speed='-1e3': a real number"),
    ('<BehaviorTree ID="M">\n<SubTree ID="S" speed="NaN"/>\n</BehaviorTree>\n'
     '<BehaviorTree ID="S"><AlwaysSuccess/></BehaviorTree>', 3, "port speed='NaN': a real number"),
    ('<BehaviorTree ID="M">\n<SubTree ID="S" __shared_blackboard="true"/>\n</BehaviorTree>\n'
     '<BehaviorTree ID="S"><AlwaysSuccess/></BehaviorTree>', 3, "__shared_blackboard is BehaviorTree.CPP v3"),
])
def test_structure_errors(tmp_path, body, line, message):
    with pytest.raises(BehaviourError) as e:
        load_tree(write(tmp_path, body))
    assert str(e.value).startswith(f"{tmp_path / 't.xml'}:{line}: "), str(e.value)
    assert message in str(e.value)


def test_subtree_model_mandatory_port(tmp_path):
    body = ('<BehaviorTree ID="M">\n<SubTree ID="S"/>\n</BehaviorTree>\n'
            '<BehaviorTree ID="S"><MoveL target="{goal}"/></BehaviorTree>\n')
    models = '<TreeNodesModel>\n<SubTree ID="S"><input_port name="goal"/></SubTree>\n</TreeNodesModel>\n'
    with pytest.raises(BehaviourError, match=r"t.xml:3: <SubTree ID='S'>: the model's mandatory port 'goal'"):
        load_tree(write(tmp_path, body, models))
    # _autoremap needs no remapping: goal is the parent's goal
    auto = body.replace('<SubTree ID="S"/>', '<SubTree ID="S" _autoremap="true"/>')
    assert load_tree(write(tmp_path, auto, models)).children[0].attrs == {"target": "{goal}"}


def test_tree_nodes_model_errors(tmp_path):
    body = '<BehaviorTree ID="M"><AlwaysSuccess/></BehaviorTree>\n'
    with pytest.raises(BehaviourError, match=r"t.xml:5: <Action> in <TreeNodesModel> needs an ID"):
        load_tree(write(tmp_path, body, '<TreeNodesModel>\n<Action name="x"/>\n</TreeNodesModel>\n'))
    with pytest.raises(BehaviourError, match=r"t.xml:5: only one <TreeNodesModel>"):
        load_tree(write(tmp_path, body, '<TreeNodesModel/>\n<TreeNodesModel/>\n'))


def test_missing_main_file(tmp_path):
    with pytest.raises(BehaviourError, match=r"nope.xml:0: cannot read"):
        load_tree(tmp_path / "nope.xml")


def test_nesting_deeper_than_btcpp_allows(tmp_path):
    body = '<BehaviorTree ID="M">\n' + "<Inverter>" * 300 + "<AlwaysSuccess/>" + "</Inverter>" * 300 + "\n</BehaviorTree>"
    with pytest.raises(BehaviourError, match=r"t.xml:3: the tree is nested deeper than 256 levels"):
        load_tree(write(tmp_path, body))


def test_subtrees_that_multiply_are_bounded(tmp_path):
    # S0 uses S1 twice, S1 uses S2 twice, ...: 2^18 leaves once expanded
    trees = "".join(f'<BehaviorTree ID="S{i}"><Sequence><SubTree ID="S{i + 1}"/><SubTree ID="S{i + 1}"/></Sequence>'
                    f"</BehaviorTree>\n" for i in range(18))
    body = f'<BehaviorTree ID="M"><SubTree ID="S0"/></BehaviorTree>\n{trees}<BehaviorTree ID="S18"><AlwaysSuccess/>' \
           "</BehaviorTree>"
    with pytest.raises(BehaviourError, match=r"expands to more than 100000 nodes"):
        load_tree(write(tmp_path, body))
