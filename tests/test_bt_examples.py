"""examples/pick_and_place_bt: the paper's cycle as a behaviour tree in the paper's cell.

The facts are the cell's (examples/pick_and_place/make_cell.py's boxes) and the tree's: the collision is on the
wait branch only and clips the blue box's wall; the near miss needs Max 128; every backend agrees."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from conftest import EXAMPLES, cli, require_backend
from voxcegar.core.result import Verdict
from workflow import verify

BT = EXAMPLES / "pick_and_place_bt"
COLLISION, NEAR, SAFE, INTERRUPTED = (BT / f"{n}.toml" for n in ("collision", "near_miss", "safe", "interrupted"))
RETREAT = "PickAndPlace/cycle/wait_for_human/retreat"
PICK_ABOVE, WAIT_POSE = np.array([0.75, 0.70, 0.89]), np.array([0.33, 0.98, 1.06])


def cell_boxes(plate_top=0.790):
    spec = importlib.util.spec_from_file_location("make_cell", EXAMPLES / "pick_and_place" / "make_cell.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.cell(plate_top)


#: the blue box's wall at x = 0.443 .. 0.453 (make_cell.py: bx1 - 0.01 .. bx1)
BLUE_WALL = ((0.443, 0.853, 0.753), (0.453, 1.103, 1.003))


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    """The CLI's JSON report of each variant (explicit, base 4, Max 128, from the files)."""
    out = {}
    for f in (COLLISION, NEAR, SAFE, INTERRUPTED):
        j = tmp_path_factory.mktemp(f.stem) / "r.json"
        r = cli("verify", str(f), "--json", str(j), "--quiet")
        assert r.returncode in (0, 1), r.stderr
        out[f.stem] = json.loads(j.read_text())
    return out


def boxes_meet(a, b):
    return all(a[0][i] <= b[1][i] and b[0][i] <= a[1][i] for i in range(3))


def test_collision_clips_the_blue_box_on_the_wait_branch(reports):
    r = reports["collision"]
    assert r["verdict"] == "unsafe"
    c = r["counterexample"]
    k = c["contact"]
    # the contacted Max voxel meets the blue box's wall, and the contact lies on the straight retreat path
    assert boxes_meet(c["voxel"]["box"], BLUE_WALL)
    p = np.array(k["position"])
    d = WAIT_POSE - PICK_ABOVE
    t = float((p - PICK_ABOVE) @ d / (d @ d))
    assert 0 < t < 1 and np.linalg.norm(PICK_ABOVE + t * d - p) < 1e-6
    assert k["motion"] == RETREAT
    assert k["motion_distance"] == pytest.approx(float(np.linalg.norm(p - PICK_ABOVE)), abs=1e-5)
    # the behaviour shows the branch: IsHumanNear succeeded, so the inverted condition failed, in the tick
    # the retreat started
    ev = c["behaviour"]
    first = next(i for i, e in enumerate(ev) if e["node"] == RETREAT)
    # (the blackboard's one variable, goal, is set only after the wait: nothing to show yet)
    assert ev[first - 1] == {"node": "PickAndPlace/cycle/wait_for_human/no_human_near/IsHumanNear",
                             "status": "SUCCESS", "pose": ev[first]["pose"], "blackboard": {}}
    assert k["branch"] == ("Inverter 'no_human_near' failed (IsHumanNear succeeded), so Fallback 'wait_for_human' "
                           "ran MoveL 'retreat' (target=wait_pose)")
    # the pick happened before: the grasp closed the gripper
    assert any(e["node"].endswith("grasp/CloseGripper") and e["status"] == "SUCCESS" for e in ev[:first])


def test_the_terminal_says_the_branch_in_words():
    r = cli("verify", str(COLLISION))
    assert r.returncode == 1
    text = " ".join(r.stdout.split())
    assert ("UNSAFE: Inverter 'no_human_near' failed (IsHumanNear succeeded), so Fallback 'wait_for_human' ran "
            "MoveL 'retreat' (target=wait_pose); 0.314 m along it the gripper touches the cell") in text


def test_without_a_human_the_cycle_is_safe(tmp_path):
    """The collision is on the recovery branch only: with IsHumanNear always failing the cycle is clear."""
    text = COLLISION.read_text().replace('IsHumanNear = "any"', 'IsHumanNear = "failure"')
    text = text.replace('"../pick_and_place/cell.binvox"', repr(str(EXAMPLES / "pick_and_place" / "cell.binvox")))
    text = text.replace('"pick_and_place.xml"', repr(str(BT / "pick_and_place.xml")))
    f = tmp_path / "no_human.toml"
    f.write_text(text)
    o = verify(f, base=4, max_res=128)
    assert o.verdict is Verdict.SAFE and o.proof == "complete"


def test_near_miss_needs_max_128(reports):
    assert reports["near_miss"]["verdict"] == "safe" and reports["near_miss"]["proof"] == "complete"
    assert reports["near_miss"]["refinements"] > 0
    # at Max 64 the raised plate's pooled voxels reach the gripper at home (2.35 cm below it, under a voxel)
    o = verify(NEAR, base=64, max_res=64)
    assert o.verdict is Verdict.UNSAFE and o.counterexample.pose == 0


def test_safe(reports):
    assert reports["safe"]["verdict"] == "safe" and reports["safe"]["proof"] == "complete"


def test_interrupted_retreat_same_collision(reports):
    r, c0 = reports["interrupted"], reports["collision"]["counterexample"]
    assert r["verdict"] == "unsafe"
    c = r["counterexample"]
    assert c["voxel"]["index"] == c0["voxel"]["index"]
    assert c["contact"]["position"] == pytest.approx(c0["contact"]["position"], abs=1e-9)
    # the ReactiveSequence re-checked IsHumanNear before every pose of the retreat: the human stayed near
    ev = c["behaviour"]
    guard = "PickAndPlace/cycle/wait_for_human/interruptible/retreat_while_near/IsHumanNear"
    moves = [i for i, e in enumerate(ev) if e["node"].endswith("/retreat")]
    assert moves and all(ev[i - 1] == {"node": guard, "status": "SUCCESS", "pose": ev[i]["pose"], "blackboard": {}}
                         for i in moves)


def test_interrupted_retreat_places_from_where_it_stopped():
    """A halted retreat: the next motion (to_place) starts from a pose on the retreat path, not at its target."""
    from voxcegar.core.scenario import load_scenario
    g = load_scenario(INTERRUPTED).behaviour.graph
    names = g.segment_names
    retreat = names.index("PickAndPlace/cycle/wait_for_human/interruptible/retreat_while_near/retreat"
                          "(target=wait_pose)")
    to_place = names.index("PickAndPlace/cycle/to_place(target=place_above)")
    starts = {tuple(np.round(g.positions[u], 9)) for u, v in g.edges()
              if g.segment_of[u] == retreat and g.segment_of[v] == to_place}
    d = WAIT_POSE - PICK_ABOVE
    mid = []
    for s in map(np.array, starts):
        t = float((s - PICK_ABOVE) @ d / (d @ d))
        assert np.linalg.norm(PICK_ABOVE + t * d - s) < 1e-9  # on the retreat path
        if 0 < t < 1 - 1e-9:
            mid.append(t)
    assert len(mid) > 10  # from many poses along it, not only from its target


# the interrupted retreat (4,281 states) through the 21 checks from Base 4 takes nusmv 72 s and bmc about 10
# minutes here: the direct run at Max 128 for it (the collision variant goes through the refinements); bmc's
# k-induction on the near miss from Base 16 takes 160 s: bmc does its direct run too
CASES = [(COLLISION, 4, 128), (INTERRUPTED, 128, 128), (SAFE, 4, 128), (NEAR, 16, 128), (NEAR, 64, 64)]
BMC = [(NEAR, 128, 128) if c[:2] == (NEAR, 16) else c for c in CASES]


@pytest.mark.slow
@pytest.mark.parametrize("backend, scenario, base, max_res",
                         [pytest.param(b, *c, id=f"{b}-{c[0].stem}-{c[1]}-{c[2]}")
                          for b, cases in (("nusmv", CASES), ("bmc", BMC)) for c in cases])
def test_every_backend_agrees_with_explicit(backend, scenario, base, max_res):
    cls = require_backend(backend)
    ref = verify(scenario, base=base, max_res=max_res)
    o = verify(scenario, base=base, max_res=max_res, backend=backend)
    assert o.verdict is ref.verdict, o.reason
    if ref.verdict is Verdict.UNSAFE:
        assert o.counterexample.real
        if "shortest" in cls.capabilities:
            assert o.counterexample.length == ref.counterexample.length
            assert o.counterexample.pose == ref.counterexample.pose
            assert o.contact.voxel == ref.contact.voxel
