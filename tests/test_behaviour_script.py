"""The script subset (core/behaviour/script.py): values worked out by hand from BehaviorTree.CPP v4's rules
(src/script_parser.cpp binding powers, operators.hpp evaluation), and one-line errors for the rest."""

from __future__ import annotations

import pytest

from voxcegar.core.behaviour.script import parse_script
from voxcegar.core.behaviour.tree import BehaviourError
from voxcegar.core.errors import InputError


def run(code, bb=None):
    return parse_script(code, "task.xml", 12).run(bb or {})


def test_assignments_and_last_value():
    value, bb = run("x := 3; y := x * 2 + 1; x += 10; y -= 2")
    assert bb == {"x": 13, "y": 5}
    assert value == 5  # an assignment's value is the value it stored


def test_precedence_follows_btcpp():
    # * over +, + over comparison, comparison over &&, && over ||, prefix tightest
    assert run("1 + 2 * 3")[0] == 7
    assert run("(1 + 2) * 3")[0] == 9
    assert run("2 - 3 - 4")[0] == -5  # left associative
    assert run("true || false && false")[0] is True  # && binds tighter than ||
    assert run("!false == true")[0] is True  # (!false) == true
    assert run("-2 * -3")[0] == 6
    assert run("1 + 2 == 3 && 4 > 3")[0] is True


def test_ternary_and_strings():
    value, bb = run("goal := near ? 'wait_pose' : 'pick_above'", {"near": True})
    assert value == "wait_pose" and bb["goal"] == "wait_pose"
    assert run("n > 1 ? 'a' : n > 0 ? 'b' : 'c'", {"n": 1})[0] == "b"  # right nesting
    # only the chosen branch runs: the other reads an unset entry without error
    assert run("true ? 1 : unset_entry")[0] == 1
    assert run("mode == 'pick'", {"mode": "pick"})[0] is True
    assert run("mode != 'pick'", {"mode": "place"})[0] is True


def test_comparison_chain_stops_at_first_false():
    assert run("1 < 2 < 3")[0] is True
    assert run("1 < 3 < 2")[0] is False
    # BehaviorTree.CPP stops the chain at the first false link, so the unset entry is never read
    assert run("2 < 1 < unset_entry")[0] is False


def test_logic_evaluates_both_operands():
    # no short circuit in BehaviorTree.CPP v4 (operators.hpp evaluates lhs and rhs first)
    with pytest.raises(BehaviourError, match="unset entry 'b'"):
        run("false && b")
    with pytest.raises(BehaviourError, match="unset entry 'b'"):
        run("true || b")


def test_run_leaves_the_input_alone():
    bb = {"n": 1}
    _, out = run("n += 1; m := n", bb)
    assert bb == {"n": 1} and out == {"n": 2, "m": 2}


def test_empty_code_has_no_value():
    assert run("") == (None, {})
    assert run(" ; ;") == (None, {})


def test_reads_and_writes():
    s = parse_script("a := b + 1; c = d; e += 1; f := g ? h : 2", "t.xml", 1)
    assert s.reads == {"b", "c", "d", "e", "g", "h"}  # '=' and '+=' need their entry
    assert s.writes == {"a", "c", "e", "f"}


def test_int_range():
    assert run("x := -32768")[1] == {"x": -32768}
    assert run("x := 32767")[1] == {"x": 32767}
    assert run("x := 0x10")[1] == {"x": 16}
    with pytest.raises(BehaviourError, match="outside -32768..32767"):
        parse_script("x := 32768", "t.xml", 1)
    with pytest.raises(BehaviourError, match="-32769, outside"):
        run("x := -32768; x -= 1")
    with pytest.raises(BehaviourError, match="outside"):
        run("x := 200 * 200")


@pytest.mark.parametrize("code, bb, message", [
    ("x + 1", {}, "reads the unset entry 'x'"),
    ("x = 1", {}, "'=' to the unset entry 'x'"),
    ("x += 1", {}, "'\\+=' to the unset entry 'x'"),
    ("x := 'a'; x = 1", {}, "stores int 1 in 'x', which holds string 'a'"),
    ("x := true; x := 1", {}, "stores int 1 in 'x'"),
    ("true == 1", {}, "compares bool True with int 1"),
    ("'a' < 'b'", {}, "needs ints"),
    ("true < false", {}, "needs ints"),
    ("1 && true", {}, "needs a bool, got int 1"),
    ("!3", {}, "needs a bool"),
    ("-true", {}, "needs an int"),
    ("'a' + 'b'", {}, "needs an int"),
    ("1 ? 2 : 3", {}, "needs a bool"),
    ("s += 1", {"s": "x"}, "needs an int"),
])
def test_runtime_errors_name_file_line_and_code(code, bb, message):
    with pytest.raises(BehaviourError, match=message) as e:
        run(code, bb)
    assert str(e.value).startswith(f"task.xml:12: script {code!r}: ")
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("code, message", [
    ("x / 2", "division is outside the subset"),
    ("x *= 2", "'\\*=' is outside the subset"),
    ("a .. b", "concatenation"),
    ("a & b", "bitwise"),
    ("a | b", "bitwise"),
    ("~a", "bitwise"),
    ("x := 1.5", "real number 1.5"),
    ("x := 1e3", "real number"),
    ("x := 'ab", "unterminated string"),
    ("x := \"ab\"", "unexpected character '\"'"),
    ("x :=", "expected an operand"),
    ("3 := x", "not a blackboard entry"),
    ("a + b := 1", "not a blackboard entry"),
    ("(x", "expected '\\)'"),
    ("x y", "expected ';' or the end"),
    ("a ? b", "expected ':'"),
    ("x # 1", "unexpected character '#'"),
])
def test_outside_the_subset_is_a_parse_error(code, message):
    with pytest.raises(BehaviourError, match=message) as e:
        parse_script(code, "task.xml", 12)
    assert isinstance(e.value, InputError)  # exit 3
    assert str(e.value).startswith("task.xml:12: script ")
    assert "column" in str(e.value)


def test_newline_in_code_keeps_one_line():
    with pytest.raises(BehaviourError) as e:
        parse_script("x := 1;\n y :=", "t.xml", 4)
    assert "\n" not in str(e.value)


def test_renamed_replaces_whole_names_only():
    s = parse_script("goal := 'pick_above'; ok := goal == 'x' && @flag; goal2 = goal", "sub.xml", 3)
    r = s.renamed({"goal": "Pick.goal", "@flag": "flag"})
    assert r.code == "Pick.goal := 'pick_above'; ok := Pick.goal == 'x' && flag; goal2 = Pick.goal"
    assert r.reads == {"Pick.goal", "flag", "goal2"}
    assert r.writes == {"Pick.goal", "ok", "goal2"}
    assert (r.file, r.line) == ("sub.xml", 3)
    # the string literal 'goal' is not a name
    assert parse_script("x := 'goal'", "t", 1).renamed({"goal": "G"}).code == "x := 'goal'"
    # a renamed script runs on the renamed entries
    assert r.run({"flag": True, "goal2": "q"})[1]["goal2"] == "pick_above"
