"""The branch in words (core/behaviour/explain.py) on hand-written trees and event lists."""

from __future__ import annotations

import pytest

from voxcegar.core.behaviour.explain import branch_words, motion_distance, motion_run
from voxcegar.core.behaviour.xml import load_tree


def tree(tmp_path, body):
    f = tmp_path / "t.xml"
    f.write_text(f'<root BTCPP_format="4"><BehaviorTree ID="M">{body}</BehaviorTree></root>')
    return load_tree(f)


def ev(node, status, pose):
    return {"node": node, "status": status, "pose": pose}


def test_a_failed_condition_in_a_fallback(tmp_path):
    t = tree(tmp_path, '<Fallback><IsClear/><MoveL target="around"/></Fallback>')
    events = [ev("M/Fallback/IsClear", "FAILURE", 0), ev("M/Fallback/MoveL", "RUNNING", 0),
              ev("M/Fallback/IsClear", "FAILURE", 1)]
    assert branch_words(events, t, "M/Fallback/MoveL", "target=around") == \
        "IsClear failed, so Fallback ran MoveL (target=around)"


def test_an_inner_child_failed_with_its_leaves(tmp_path):
    t = tree(tmp_path, '<Sequence name="cycle"><MoveL target="a"/><Fallback name="f"><Sequence name="try">'
                       '<IsClear/><IsFree/></Sequence><MoveL name="wait" target="w"/></Fallback></Sequence>')
    events = [ev("M/cycle/MoveL", "RUNNING", 0), ev("M/cycle/MoveL", "SUCCESS", 1),
              ev("M/cycle/f/try/IsClear", "SUCCESS", 1), ev("M/cycle/f/try/IsFree", "FAILURE", 1),
              ev("M/cycle/f/wait", "RUNNING", 1), ev("M/cycle/f/wait", "RUNNING", 2)]
    assert branch_words(events, t, "M/cycle/f/wait") == \
        "Sequence 'try' failed (IsClear succeeded, IsFree failed), so Fallback 'f' ran MoveL 'wait'"


def test_if_then_else_branches(tmp_path):
    t = tree(tmp_path, '<IfThenElse><IsClear/><MoveL name="go" target="a"/><MoveL name="wait" target="w"/>'
                       '</IfThenElse>')
    yes = [ev("M/IfThenElse/IsClear", "SUCCESS", 0), ev("M/IfThenElse/go", "RUNNING", 0)]
    no = [ev("M/IfThenElse/IsClear", "FAILURE", 0), ev("M/IfThenElse/wait", "RUNNING", 0)]
    assert branch_words(yes, t, "M/IfThenElse/go") == "IsClear succeeded, so IfThenElse ran MoveL 'go'"
    assert branch_words(no, t, "M/IfThenElse/wait") == "IsClear failed, so IfThenElse ran MoveL 'wait'"


def test_plain_flow_names_the_parent(tmp_path):
    t = tree(tmp_path, '<Sequence name="cycle"><MoveL name="a" target="a"/><MoveL name="b" target="b"/></Sequence>')
    events = [ev("M/cycle/a", "RUNNING", 0), ev("M/cycle/a", "SUCCESS", 1), ev("M/cycle/b", "RUNNING", 1)]
    assert branch_words(events, t, "M/cycle/b") == "Sequence 'cycle' ran MoveL 'b'"
    assert branch_words(events, t, "M/cycle/nowhere") is None
    assert branch_words(events[:2], t, "M/cycle/b") is None  # b never ran


def test_motion_run_starts_after_a_halt():
    # the motion ran at ticks 0-1, was halted at tick 2 (no event of it), ran again from tick 3
    events = [ev("g", "SUCCESS", 0), ev("m", "RUNNING", 0), ev("g", "SUCCESS", 1), ev("m", "RUNNING", 1),
              ev("g", "FAILURE", 2), ev("g", "SUCCESS", 3), ev("m", "RUNNING", 3), ev("g", "SUCCESS", 4),
              ev("m", "RUNNING", 4)]
    assert motion_run(events, "m") == 6
    assert motion_run(events, "x") is None
    # a finished run: the streak ends with its SUCCESS tick; later ticks without it are skipped
    done = [ev("m", "RUNNING", 0), ev("m", "RUNNING", 1), ev("m", "SUCCESS", 2), ev("n", "RUNNING", 2)]
    assert motion_run(done, "m") == 0


def test_motion_distance_from_where_the_motion_started():
    steps = [{"segment": "start", "position": [0.0, 0.0, 0.0]}, {"segment": "a", "position": [0.1, 0.0, 0.0]},
             {"segment": "a", "position": [0.2, 0.0, 0.0]}, {"segment": "b", "position": [0.2, 0.1, 0.0]},
             {"segment": "b", "position": [0.2, 0.2, 0.0]}]
    # contact on the step 3 -> 4, at (0.2, 0.15, 0): b started at step 2 (0.2, 0, 0)
    d, j = motion_distance(steps, 4, [0.2, 0.15, 0.0])
    assert d == pytest.approx(0.15) and j == 2
    d, j = motion_distance(steps, 1, [0.05, 0.0, 0.0])
    assert d == pytest.approx(0.05) and j == 0


def test_a_retry_after_a_failure(tmp_path):
    # a protective stop (motion_failure = "anywhere"): the approach failed, the retry runs it again from there
    t = tree(tmp_path, '<RetryUntilSuccessful num_attempts="3"><Sequence name="grasp">'
                       '<MoveL name="down" target="pick"/><CloseGripper/></Sequence></RetryUntilSuccessful>')
    base = "M/RetryUntilSuccessful/grasp"
    events = [ev(f"{base}/down", "RUNNING", 0), ev(f"{base}/down", "FAILURE", 1), ev(f"{base}/down", "RUNNING", 1)]
    assert branch_words(events, t, f"{base}/down") == \
        "down failed, so RetryUntilSuccessful tried again, so Sequence 'grasp' ran MoveL 'down'"
