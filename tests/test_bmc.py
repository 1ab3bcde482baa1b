"""The pySMT BMC backend: translation semantics, proofs, bounds, solvers, traces."""

from __future__ import annotations

import sys
import pathlib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(pathlib.Path(__file__).parent))

from corpus import CORPUS, counter_safe, modular_safe  # noqa: E402
from voxcegar.backends import bmc_engine  # noqa: E402
from voxcegar.backends.bmc import BmcBackend, Translator, installed_solvers, model_width  # noqa: E402
from voxcegar.backends.explicit import ExplicitBackend  # noqa: E402
from voxcegar.core.model import (And, Binary, BoolType, Case, Const, EnumType, Ite, IntType,  # noqa: E402
                                 Lookup, Model, Neg, Not, Or, Var, evaluate)
from voxcegar.core.result import Proof, Verdict, replay  # noqa: E402

SAFE_CORPUS = [c for c in CORPUS if c[2] is Verdict.SAFE]
UNSAFE_CORPUS = [c for c in CORPUS if c[2] is Verdict.UNSAFE]


def _need(solver: str) -> None:
    if solver not in installed_solvers():
        from conftest import missing
        missing(f"pySMT solver {solver} is not installed (pip install {solver}"
                f"{'-solver' if solver == 'z3' else ''})")


# ---------------------------------------------------------------- translation semantics

X, Y, E, B = Var("x"), Var("y"), Var("e"), Var("b")
SEM_STATE = {"x": IntType(-8, 8), "y": IntType(0, 5), "e": EnumType(("lo", "mid", "hi")), "b": BoolType()}
SEM_DEFINES = {"d": Binary("-", Binary("*", X, Y), Const(3))}

small = st.integers(-9, 9)
divisor = st.integers(-4, 4).filter(lambda v: v != 0)


def _int_exprs(bools):
    leaves = st.one_of(small.map(Const), st.sampled_from([X, Y, E, Var("d")]))

    def extend(inner):
        return st.one_of(
            inner.map(Neg),
            st.tuples(st.sampled_from(["+", "-", "*"]), inner, inner).map(lambda t: Binary(*t)),
            st.tuples(st.sampled_from(["/", "mod"]), inner, divisor).map(lambda t: Binary(t[0], t[1], Const(t[2]))),
            st.tuples(bools, inner, inner).map(lambda t: Ite(*t)),
            st.tuples(st.lists(st.tuples(bools, inner), min_size=1, max_size=3), inner)
              .map(lambda t: Case(tuple(t[0]), t[1])),
            st.tuples(st.lists(small, min_size=1, max_size=12), inner, small)
              .map(lambda t: Lookup(tuple(t[0]), t[1], t[2])),
        )

    return st.recursive(leaves, extend, max_leaves=6)


def _bool_exprs():
    base_bools = st.one_of(st.booleans().map(Const), st.just(B),
                           st.tuples(st.sampled_from(["<", "<=", ">", ">=", "=", "!="]),
                                     st.sampled_from([X, Y, E]), small.map(Const)).map(lambda t: Binary(*t)))
    ints = _int_exprs(base_bools)

    def extend(inner):
        return st.one_of(
            inner.map(Not),
            st.lists(inner, min_size=2, max_size=3).map(lambda a: And(tuple(a))),
            st.lists(inner, min_size=2, max_size=3).map(lambda a: Or(tuple(a))),
            st.tuples(st.sampled_from(["->", "<->", "=", "!="]), inner, inner).map(lambda t: Binary(*t)),
            st.tuples(st.sampled_from(["<", "<=", ">", ">=", "=", "!="]), ints, ints).map(lambda t: Binary(*t)),
        )

    return st.recursive(base_bools, extend, max_leaves=5), ints


BOOLS, INTS = _bool_exprs()
VALUES = st.fixed_dictionaries({"x": st.integers(-8, 8), "y": st.integers(0, 5),
                                "e": st.integers(0, 2), "b": st.integers(0, 1)})


def _solver_value(expr, values, solver="z3"):
    """The value of ``expr`` under ``values`` as the SMT solver computes it from the translation."""
    from pysmt.environment import Environment, pop_env, push_env
    inv = Binary("=", expr, expr)  # bounds() then covers every node of expr
    model = Model("sem", dict(SEM_STATE), defines=dict(SEM_DEFINES),
                  init={v: (Const(0),) for v in SEM_STATE}, next={v: (Var(v),) for v in SEM_STATE},
                  invariants={"probe": inv})
    env = Environment()
    push_env(env)
    try:
        width, bd = model_width(model)
        tr = Translator(model, env.formula_manager, width, bd)
        frame = tr.frame("t", list(SEM_STATE))
        term = tr.term(expr, frame, {})
        m = env.formula_manager
        with env.factory.Solver(name=solver, logic="QF_BV") as s:
            for n, sym in frame.items():
                s.add_assertion(m.Iff(sym, m.Bool(bool(values[n]))) if n == "b"
                                else m.Equals(sym, m.SBV(values[n], width)))
            assert s.solve()
            v = s.get_value(term)
        if v.is_bool_constant():
            return int(bool(v.constant_value()))
        x = int(v.constant_value())
        return x - (1 << width) if x >= (1 << (width - 1)) else x
    finally:
        pop_env()


def _reference(expr, values):
    import numpy as np
    model = Model("sem", dict(SEM_STATE), defines=dict(SEM_DEFINES))
    return int(evaluate(expr, {n: np.int64(v) for n, v in values.items()}, model))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(INTS, VALUES)
def test_integer_translation_agrees_with_the_reference(expr, values):
    assert _solver_value(expr, values) == _reference(expr, values)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(BOOLS, VALUES)
def test_boolean_translation_agrees_with_the_reference(expr, values):
    assert _solver_value(expr, values) == _reference(expr, values)


@pytest.mark.parametrize("a,b", [(-7, 2), (7, -2), (-7, -2), (7, 2), (-1, 3), (0, -5), (-8, 8)])
def test_division_and_mod_truncate_toward_zero(a, b):
    vals = {"x": a, "y": 0, "e": 0, "b": 0}
    q = int(a / b)  # truncation, as in SMV and C
    assert _solver_value(Binary("/", X, Const(b)), vals) == q
    assert _solver_value(Binary("mod", X, Const(b)), vals) == a - q * b


def test_lookup_out_of_range_gives_the_default():
    vals = {"x": -3, "y": 5, "e": 0, "b": 0}
    assert _solver_value(Lookup((4, 4, 5), X, 9), vals) == 9
    assert _solver_value(Lookup((4, 4, 5), Y, -2), vals) == -2
    assert _solver_value(Lookup((4, 4, 5, 6, 6, 1), Y, -2), vals) == 1


# ---------------------------------------------------------------- verdicts, proofs, bounds


@pytest.mark.parametrize("opts", [{}, {"threshold": False}, {"search": "linear"},
                                  {"threshold": False, "search": "linear"}],
                         ids=["default", "induction-only", "linear", "linear-induction-only"])
@pytest.mark.parametrize("name,build,verdict,length", CORPUS, ids=[c[0] for c in CORPUS])
def test_corpus_under_every_engine_setting(opts, name, build, verdict, length):  # noqa: ARG001  (CORPUS rows)
    model = build().validate()
    res = BmcBackend(**opts).check(model, timeout=60)
    _assert_corpus_answer(model, res, verdict, length)
    if verdict is not Verdict.UNSAFE:
        assert res.proof in (Proof.K_INDUCTION, Proof.THRESHOLD)
        assert isinstance(res.stats["k"], int)


def _assert_corpus_answer(model, res, verdict, length) -> None:
    """The corpus's verdict; a counterexample of its length that replays and names every variable each step."""
    assert res.verdict is verdict, res.reason
    if verdict is Verdict.UNSAFE:
        assert res.trace.length == length
        assert replay(model, res.trace).length == length
        names = set(model.state) | set(model.inputs)
        assert all(set(step) == names for step in res.trace.steps)


def test_simple_path_k_induction_proves_modular_safe_at_eight():
    res = BmcBackend(threshold=False).check(modular_safe())
    assert res.verdict is Verdict.SAFE and res.proof is Proof.K_INDUCTION
    assert res.stats["k"] == 8  # the unreachable 8-cycle through (3, 5) has 8 distinct states


def test_threshold_is_the_reachability_diameter():
    res = BmcBackend(induction=False).check(modular_safe())
    assert res.verdict is Verdict.SAFE and res.proof is Proof.THRESHOLD
    assert res.stats["k"] == 7 and res.stats["threshold"] == 7


def test_counter_safe_is_one_inductive():
    res = BmcBackend(threshold=False).check(counter_safe())
    assert (res.verdict, res.proof, res.stats["k"]) == (Verdict.SAFE, Proof.K_INDUCTION, 1)


@pytest.mark.parametrize("name,build,verdict,length", CORPUS, ids=[c[0] for c in CORPUS])
def test_corpus_without_the_z3_shortcuts(monkeypatch, name, build, verdict, length):  # noqa: ARG001  (CORPUS rows)
    """z3 through pySMT only, as every other solver: the path's steps translated one by one, models read
    with get_value (the z3 template and the batched model reading are off)."""
    monkeypatch.setattr(bmc_engine, "Z3_DIRECT", False)
    model = build().validate()
    backend = BmcBackend()
    for _ in range(2):  # the second check on the kept path
        res = backend.check(model, timeout=60)
        _assert_corpus_answer(model, res, verdict, length)
    assert res.stats["path_reused"]


@pytest.mark.parametrize("max_depth", range(0, 12))
@pytest.mark.parametrize("name,build,verdict,length", SAFE_CORPUS, ids=[c[0] for c in SAFE_CORPUS])
def test_a_bounded_search_is_never_safe(name, build, verdict, length, max_depth):  # noqa: ARG001  (CORPUS rows)
    res = BmcBackend(induction=False, threshold=False, max_depth=max_depth).check(build())
    assert res.verdict is Verdict.UNKNOWN
    assert f"depth limit {max_depth}" in res.reason and res.stats["depth"] == max_depth


def test_depth_limit_below_the_needed_k_is_unknown():
    for opts in ({"threshold": False, "max_depth": 7}, {"induction": False, "max_depth": 6}):
        res = BmcBackend(**opts).check(modular_safe())
        assert res.verdict is Verdict.UNKNOWN, opts
        assert "no proof" in res.reason


def test_timeout_is_unknown_with_the_depth_reached():
    res = BmcBackend(induction=False, threshold=False).check(counter_safe(), timeout=0.3)
    assert res.verdict is Verdict.UNKNOWN and "timeout" in res.reason
    assert res.stats["depth"] >= 0


def test_stats_and_progress():
    seen = []
    res = BmcBackend(search="linear").check(CORPUS[0][1](), progress=seen.append)
    assert [p["depth"] for p in seen] == list(range(7))  # depths 0..6 done; 7 holds the counterexample
    seen = []
    BmcBackend(search="doubling").check(CORPUS[0][1](), progress=seen.append)
    assert [p["depth"] for p in seen] == [0, 2, 6]  # ranges (0, 2], (2, 6]; (6, 14] holds it at 7
    for key in ("depth", "solver_seconds", "solver_calls", "solver", "width"):
        assert key in res.stats
    assert res.stats["solver"].startswith("z3 ")


def test_a_next_value_leaving_its_range_is_an_error_like_explicit():
    x = Var("x")
    m = Model("escape", {"x": IntType(0, 5)}, init={"x": (Const(0),)}, next={"x": (x + 1,)},
              invariants={"ok": x.ge(0)})
    with pytest.raises(ValueError, match="leaves its range"):
        ExplicitBackend().check(m)
    with pytest.raises(ValueError, match="leaves its range"):
        BmcBackend().check(m)


def test_shortest_counterexample_through_a_choice_and_inputs():
    # p runs 0..20 or jumps by 3; input d in -1..1 reads p + d = 13 first at p = 12 via 4 jumps
    p, d = Var("p"), Var("d")
    m = Model("jumps", {"p": IntType(0, 20)}, inputs={"d": IntType(-1, 1)},
              init={"p": (Const(0),)}, next={"p": (Ite(p.lt(20), p + 1, p), Ite(p.lt(18), p + 3, p))},
              invariants={"probe": (p + d).ne(13)})
    ref = ExplicitBackend().check(m)
    for opts in ({}, {"search": "linear"}):
        res = BmcBackend(**opts).check(m)
        assert res.trace.length == ref.trace.length == 5


# ---------------------------------------------------------------- solvers


@pytest.mark.parametrize("solver", ["z3", "cvc5"])
@pytest.mark.parametrize("name,build,verdict,length", CORPUS, ids=[c[0] for c in CORPUS])
def test_corpus_with_each_solver(solver, name, build, verdict, length):  # noqa: ARG001  (CORPUS rows)
    _need(solver)
    res = BmcBackend(solver=solver, threshold=False).check(build().validate(), timeout=60)
    assert res.verdict is verdict, res.reason
    assert res.stats["solver"].startswith(solver + " ")
    if verdict is Verdict.UNSAFE:
        assert res.trace.length == length


def test_unknown_solver_fails_at_selection():
    with pytest.raises(ValueError, match=r"SMT solver 'nosuch' is not installed \(installed pySMT solvers: .*z3 "):
        BmcBackend(solver="nosuch")


def test_availability_names_the_solvers_and_versions():
    ok, detail = BmcBackend.availability()
    assert ok and "pySMT 0.9" in detail and "z3 " in detail


def test_bad_option_values_are_refused():
    with pytest.raises(ValueError, match="search"):
        BmcBackend(search="sideways")
    with pytest.raises(ValueError, match="induction"):
        BmcBackend(induction="maybe")
    assert BmcBackend(induction="false").opts["induction"] is False


# ---------------------------------------------------------------- the scenarios


def _examples():
    from conftest import EXAMPLES
    pp = EXAMPLES / "pick_and_place"
    from workflow import verify
    return pp, verify


@pytest.mark.parametrize("scenario,base,max_res", [("collision", 16, 16), ("collision", 2, 32),
                                                   ("near_miss", 4, 32), ("safe", 2, 32)])
def test_scenarios_agree_with_explicit(scenario, base, max_res):
    pp, verify = _examples()
    path = pp / f"{scenario}.toml"
    ref = verify(path, base=base, max_res=max_res)
    o = verify(path, base=base, max_res=max_res, backend="bmc")
    assert o.verdict is ref.verdict, o.reason
    if ref.verdict is Verdict.UNSAFE:
        assert (o.counterexample.length, o.counterexample.pose) == (ref.counterexample.length,
                                                                    ref.counterexample.pose)
        assert o.refinements == ref.refinements
    else:
        assert o.proof in ("k-induction", "completeness-threshold")


def test_safe_scenario_is_proved_with_its_proof_kind():
    pp, verify = _examples()
    o = verify(pp / "safe.toml", base=64, max_res=64, backend="bmc")
    assert o.verdict is Verdict.SAFE and o.proof in ("k-induction", "completeness-threshold")


def test_the_path_is_reused_across_checks_with_the_same_transitions():
    x = Var("x")

    def build(inv):
        return Model("reuse", {"x": IntType(0, 30)}, inputs={"d": IntType(0, 2)}, init={"x": (Const(0),)},
                     next={"x": (Ite(x.lt(30), x + 1, x),)}, invariants={"inv": inv})

    runs = [(x.ne(12), 13), ((x + Var("d")).lt(33), None), (x.ne(20), 21), ((x + Var("d")).ne(5), 4)]
    backend = BmcBackend()  # the path is kept by the backend object, across the checks of a run
    for i, (inv, length) in enumerate(runs):
        res = backend.check(build(inv))
        if i:
            assert res.stats["path_reused"]
        if length is None:
            assert res.verdict is Verdict.SAFE
        else:
            assert res.verdict is Verdict.UNSAFE and res.trace.length == length


def test_a_range_error_inside_a_doubling_window_is_still_found():
    # every run dies at x = 5 (x + 1 leaves 0..5): a path formula without stuttering would be
    # unsatisfiable beyond depth 5 and a depth-range query up to 6 would wrongly find nothing
    x = Var("x")
    m = Model("dead_end", {"x": IntType(0, 5)}, init={"x": (Const(0),)}, next={"x": (x + 1,)},
              invariants={"ok": x.ge(0)})
    for opts in ({"search": "linear"}, {"search": "linear", "threshold": False}, {}):
        with pytest.raises(ValueError, match="leaves its range"):
            BmcBackend(**opts).check(m)


@pytest.mark.parametrize("solver", ["z3", "cvc5"])
def test_timeout_with_each_solver(solver):
    _need(solver)
    res = BmcBackend(solver=solver, induction=False, threshold=False).check(counter_safe(), timeout=0.2)
    assert res.verdict is Verdict.UNKNOWN and "timeout" in res.reason


def test_a_reused_path_forgets_the_previous_time_limit():
    x = Var("x")
    m = Model("long", {"x": IntType(0, 60)}, init={"x": (Const(0),)}, next={"x": (Ite(x.lt(60), x + 1, x),)},
              invariants={"not_sixty": x.ne(60)})
    backend = BmcBackend(threshold=False)
    backend.check(m, timeout=5)
    res = backend.check(m)
    assert res.stats["path_reused"] and res.verdict is Verdict.UNSAFE and res.trace.length == 61


def _probe_model(seed: int, poses: int = 160, boxes: int = 25) -> Model:
    """A small model shaped like core/encode.py's: pose tables, probe offsets, boxes, a branch."""
    import numpy as np
    from voxcegar.core.model import conj, disj
    rng = np.random.default_rng(seed)
    pose = Var("pose")
    pts = np.clip(np.cumsum(rng.integers(-1, 2, size=(poses, 3)), axis=0) // 2 + 20, 0, 40)
    defines = {}
    for ax, a in enumerate("xyz"):
        defines[f"c{a}"] = Lookup(tuple(int(v) for v in pts[:, ax]), pose, int(pts[0, ax]))
        defines[f"v{a}"] = Var(f"c{a}") + Var(f"o{a}")
        defines[f"g{a}"] = Lookup((9, 4, 1, 0, 1, 4, 9), Var(f"o{a}") + 3, 99)
    defines["reach"] = (Var("gx") + Var("gy") + Var("gz")).le(9)
    V = [Var("vx"), Var("vy"), Var("vz")]
    los = rng.integers(0, 40, size=(boxes, 3))
    defines["solid"] = disj([conj([c for v, lo in zip(V, row, strict=True) for c in (v.ge(int(lo)), v.le(int(lo) + 1))])
                             for row in los])
    mid = poses // 2
    opts = (Case(((pose.eq(poses - 1), Const(poses - 1)), (pose.eq(mid), Const(mid + 1))), pose + 1),
            Case(((pose.eq(poses - 1), Const(poses - 1)), (pose.eq(mid), Const(poses - 20))), pose + 1))
    return Model("probe", {"pose": IntType(0, poses - 1)}, inputs={f"o{a}": IntType(-3, 3) for a in "xyz"},
                 defines=defines, init={"pose": (Const(0),)}, next={"pose": opts},
                 invariants={"no_collision": Not(And((Var("reach"), Var("solid"))))}).validate()


@pytest.mark.parametrize("seed", range(6))
def test_probe_models_agree_with_explicit(seed):
    m = _probe_model(seed)
    ref = ExplicitBackend().check(m)
    res = BmcBackend().check(m)
    assert res.verdict is ref.verdict
    if ref.verdict is Verdict.UNSAFE:
        assert res.trace.length == ref.trace.length
    res2 = BmcBackend(threshold=False, search="doubling").check(m, timeout=60)
    assert res2.verdict in (ref.verdict, Verdict.UNKNOWN)
    if ref.verdict is Verdict.UNSAFE:
        assert res2.trace.length == ref.trace.length


def test_unreachable_bad_poses_need_the_threshold_or_a_deep_induction():
    # poses 11..49 are skipped (10 -> 50); pose 30 would be bad but is unreachable
    pose = Var("pose")
    m = Model("skip", {"pose": IntType(0, 59)}, init={"pose": (Const(0),)},
              next={"pose": (Case(((pose.eq(10), Const(50)), (pose.eq(59), Const(59))), pose + 1),)},
              invariants={"not_30": pose.ne(30)})
    assert ExplicitBackend().check(m).verdict is Verdict.SAFE
    thr = BmcBackend().check(m)
    assert (thr.verdict, thr.proof, thr.stats["k"]) == (Verdict.SAFE, Proof.THRESHOLD, 20)  # 0..10, 50..59
    ind = BmcBackend(threshold=False).check(m)
    # the longest simple path into 30 is 11..30 (20 states): k = 20 closes
    assert (ind.verdict, ind.proof, ind.stats["k"]) == (Verdict.SAFE, Proof.K_INDUCTION, 20)
    assert BmcBackend(threshold=False, max_depth=19).check(m).verdict is Verdict.UNKNOWN


def test_checks_on_one_path_stay_shortest_whatever_the_last_depth():
    """One backend, one transition part, bad states that move earlier, later and away (the refinement loop's
    checks on one path): the doubling search asks at the last counterexample's depth first, and every answer
    is still the explicit backend's (shortest lengths, the proof at the end)."""
    p, k = Var("p"), Var("k")

    def walk(bad: set[int]) -> Model:
        hit = Or(tuple(And((p.eq(b), k.eq(1))) for b in sorted(bad))) if bad else Const(False)
        return Model("walk", {"p": IntType(0, 40)}, inputs={"k": IntType(0, 1)}, init={"p": (Const(0),)},
                     next={"p": (Ite(p.lt(40), p + 1, p), Ite(p.lt(39), p + 2, p))},
                     invariants={"ok": Not(hit)}).validate()

    bmc = BmcBackend(search="doubling")
    for bad in ({10}, {10}, {4, 30}, {30}, {37}, {38, 6}, set(), {21}):
        m = walk(bad)
        ref, res = ExplicitBackend().check(m), bmc.check(m)
        assert res.verdict is ref.verdict, bad
        if ref.verdict is Verdict.UNSAFE:
            assert res.trace.length == ref.trace.length, bad
            assert replay(m, res.trace).length == ref.trace.length
        else:
            assert res.proof is not None
    assert bmc._path is not None and bmc._path.checks == 8   # one path served every check


def test_a_new_transition_part_keeps_the_last_depth_only_as_a_guess():
    """The refinement loop's motion refinement changes the transition part (a new path), and the hit moves
    little: the new path starts its search at the last counterexample's depth, galloping down or up from
    it, and the answers are still the explicit backend's (shortest, or the proof)."""
    p, k = Var("p"), Var("k")

    def walk(jump: int, bad: set[int]) -> Model:
        hit = Or(tuple(And((p.eq(b), k.eq(1))) for b in sorted(bad))) if bad else Const(False)
        return Model("walk", {"p": IntType(0, 60)}, inputs={"k": IntType(0, 1)}, init={"p": (Const(0),)},
                     next={"p": (Ite(p.lt(60), p + 1, p), Ite(p.lt(60 - jump), p + jump, p))},
                     invariants={"ok": Not(hit)}).validate()

    bmc = BmcBackend(search="doubling")
    last = None
    for jump, bad in ((2, {40}), (3, {40}), (3, {41}), (4, {41}), (5, {2, 57}), (2, {57}), (3, {59}), (4, set()),
                      (2, {1}), (3, {0}), (2, {58})):
        m = walk(jump, bad)
        ref, res = ExplicitBackend().check(m), bmc.check(m)
        assert res.verdict is ref.verdict, (jump, bad)
        assert bmc._path is not None and bmc._path.checks == 1 or res.stats["path_reused"]
        if ref.verdict is Verdict.UNSAFE:
            assert res.trace.length == ref.trace.length, (jump, bad)
            assert replay(m, res.trace).length == ref.trace.length
            last = res.trace.length - 1
        else:
            assert res.proof is not None
        assert bmc._path.last_depth == last


def test_a_proof_after_a_counterexample_has_the_fresh_backends_kind():
    """Checks on one kept path that start from the last counterexample's depth (also when it is the threshold
    itself) give a SAFE answer the proof kind and k of a backend without a last depth."""
    pose = Var("pose")

    def skip(bad: set[int]) -> Model:  # poses 11..49 are skipped (10 -> 50): D = 20
        inv = And(tuple(pose.ne(b) for b in sorted(bad))) if bad else Const(True)
        return Model("skip", {"pose": IntType(0, 59)}, init={"pose": (Const(0),)},
                     next={"pose": (Case(((pose.eq(10), Const(50)), (pose.eq(59), Const(59))), pose + 1),)},
                     invariants={"inv": inv}).validate()

    kept = BmcBackend()
    for bad in ({5}, {30}, {5}, set(), {59}, set(), {59}, {30}, {7}, {10}, set()):
        m = skip(bad)
        ref, res = BmcBackend().check(m), kept.check(m)
        assert res.verdict is ref.verdict is ExplicitBackend().check(m).verdict, bad
        if ref.verdict is Verdict.UNSAFE:
            assert res.trace.length == ref.trace.length, bad
        else:
            assert (res.proof, res.stats["k"]) == (ref.proof, ref.stats["k"]), bad
    assert kept._path is not None and kept._path.checks == 11
