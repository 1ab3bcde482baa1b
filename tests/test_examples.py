"""The bundled pick-and-place scenarios: the facts the paper's tables rest on."""

import pytest

from conftest import EXAMPLES, backend_names, require_backend
from voxcegar.core.result import Verdict
from workflow import verify

PP = EXAMPLES / "pick_and_place"
COLLISION, NEAR, SAFE = PP / "collision.toml", PP / "near_miss.toml", PP / "safe.toml"
MAXES = [2, 4, 8, 16, 32, 64, 128]


@pytest.fixture(scope="module")
def direct_collision():
    return {m: verify(COLLISION, base=m, max_res=m) for m in MAXES}


def test_collision_direct_runs_like_table_one(direct_collision):
    res = direct_collision
    assert all(o.verdict is Verdict.UNSAFE for o in res.values())
    assert res[2].counterexample.length == 1 and res[2].counterexample.pose == 0  # the initial pose
    lengths = [res[m].counterexample.length for m in MAXES]
    assert lengths == sorted(lengths), "a coarser grid never gives a longer counterexample"
    assert lengths[0] < lengths[-1]
    # at Max 128 the gripper really touches the middle tray's rim
    assert res[128].counterexample.steps[-1]["segment"] == "to_place_large"


def test_collision_at_128_is_real(direct_collision):
    assert direct_collision[128].counterexample.real


@pytest.mark.parametrize("base", [2, 4, 8, 16, 32, 64])
def test_workflow_equals_direct_at_max(direct_collision, base):
    w = verify(COLLISION, base=base, max_res=128)
    d = direct_collision[128]
    assert w.verdict is Verdict.UNSAFE
    assert w.counterexample.length == d.counterexample.length
    assert w.counterexample.pose == d.counterexample.pose
    assert w.refinements > 0


@pytest.mark.parametrize("max_res", [16, 32, 64])
def test_workflow_equals_direct_at_lower_max(direct_collision, max_res):
    w = verify(COLLISION, base=2, max_res=max_res)
    d = direct_collision[max_res]
    assert (w.counterexample.length, w.counterexample.pose) == (d.counterexample.length, d.counterexample.pose)


def test_paper_mode_refines_to_max_and_agrees(direct_collision):
    w = verify(COLLISION, base=4, max_res=128, paper_mode=True)
    assert w.verdict is Verdict.UNSAFE
    assert w.counterexample.leaf.res == 128
    assert w.counterexample.length == direct_collision[128].counterexample.length
    assert w.refinements >= verify(COLLISION, base=4, max_res=128).refinements


def test_near_miss_collides_at_64_not_at_128():
    assert verify(NEAR, base=64, max_res=64).verdict is Verdict.UNSAFE
    d = verify(NEAR, base=128, max_res=128)
    assert d.verdict is Verdict.SAFE and d.proof == "complete"
    w = verify(NEAR, base=4, max_res=128)
    assert w.verdict is Verdict.SAFE and w.refinements > 0


@pytest.mark.parametrize("max_res", [2, 128])
def test_safe_is_safe_even_at_2(max_res):
    o = verify(SAFE, base=min(2, max_res), max_res=max_res)
    assert o.verdict is Verdict.SAFE and o.proof == "complete" and o.refinements == 0


@pytest.mark.parametrize("backend", [b for b in backend_names() if b != "explicit"])
@pytest.mark.parametrize("scenario,base,max_res", [(COLLISION, 8, 8), (COLLISION, 2, 16), (SAFE, 2, 16),
                                                   (NEAR, 4, 16), (COLLISION, 128, 128), (COLLISION, 4, 128),
                                                   (NEAR, 64, 64), (SAFE, 2, 128)])
def test_every_backend_agrees_with_explicit(backend, scenario, base, max_res):
    cls = require_backend(backend)
    ref = verify(scenario, base=base, max_res=max_res)
    o = verify(scenario, base=base, max_res=max_res, backend=backend)
    assert o.verdict is ref.verdict, o.reason
    if ref.verdict is Verdict.UNSAFE and "shortest" in cls.capabilities:
        assert o.counterexample.length == ref.counterexample.length
        assert o.counterexample.pose == ref.counterexample.pose
        assert o.counterexample.real


@pytest.mark.parametrize("max_res", [16, 64, 128])
def test_the_cell_as_a_mesh_gives_the_same_answers(direct_collision, max_res):
    """cell.stl holds the same boxes as cell.binvox: the mesh path must agree with the grid path."""
    from conftest import need
    need("trimesh")
    o = verify(PP / "collision_mesh.toml", base=max_res, max_res=max_res)
    d = direct_collision[max_res]
    assert o.verdict is Verdict.UNSAFE
    assert (o.counterexample.length, o.counterexample.pose) == (d.counterexample.length, d.counterexample.pose)
    w = verify(PP / "collision_mesh.toml", base=4, max_res=max_res)  # the workflow on the mesh, same Max
    assert (w.counterexample.length, w.counterexample.pose) == (d.counterexample.length, d.counterexample.pose)
    assert w.contact is not None and w.contact.voxel == d.contact.voxel
