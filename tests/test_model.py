"""The model IR: validation, reference evaluator, bounds, printer."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from voxcegar.core.model import (Binary, Case, Const, IntType, Ite, Lookup, Model, ModelError, Neg, Not, Var,
                                 bounds, evaluate)
from voxcegar.core.model_text import format_expr, format_model

X, Y = Var("x"), Var("y")
M = Model("m", {"x": IntType(-9, 9), "y": IntType(0, 5)}, init={"x": (Const(0),), "y": (Const(0),)},
          next={"x": (X,), "y": (Y,)}, invariants={"ok": Const(True)})


def test_truncating_division_and_mod():
    env = {"x": np.arange(-9, 10)}
    q = evaluate(Binary("/", X, Const(2)), env)
    r = evaluate(Binary("mod", X, Const(2)), env)
    assert list(q[:3]) == [-4, -4, -3] and q[2] == -3  # -7 / 2 = -3
    assert evaluate(Binary("mod", Const(-7), Const(2)), {}) == -1
    assert (q * 2 + r == env["x"]).all()


def test_division_needs_a_constant_divisor():
    with pytest.raises(ValueError):
        Binary("/", X, Y)
    with pytest.raises(ValueError):
        Binary("mod", X, Const(0))


def test_lookup_default_out_of_range_and_case_default():
    e = Lookup((5, 6, 7), X, 9)
    assert list(evaluate(e, {"x": np.array([-1, 0, 2, 3])})) == [9, 5, 7, 9]
    c = Case(((X.lt(0), Const(1)), (X.lt(5), Const(2))), Const(3))
    assert list(evaluate(c, {"x": np.array([-3, 3, 7])})) == [1, 2, 3]


def test_validate_catches_encoder_bugs():
    bad = [
        Model("a", {"x": IntType(0, 1)}, init={"x": (Const(0),)}, next={"x": (Var("nope"),)},
              invariants={"ok": Const(True)}),
        Model("a", {"x": IntType(0, 1)}, init={"x": (X,)}, next={"x": (X,)}, invariants={"ok": Const(True)}),
        Model("a", {"X": IntType(0, 1)}, init={"X": (Const(0),)}, next={"X": (Var("X"),)},
              invariants={"ok": Const(True)}),
        Model("a", {"x": IntType(0, 1)}, defines={"d": Var("e"), "e": Var("d")}, init={"x": (Const(0),)},
              next={"x": (X,)}, invariants={"ok": Var("d")}),
        Model("a", {"x": IntType(0, 1)}, init={"x": (Const(0),)}, next={"x": (X,)}, invariants={}),
    ]
    for m in bad:
        with pytest.raises(ModelError):
            m.validate()


exprs = st.recursive(
    st.one_of(st.sampled_from([X, Y]), st.integers(-5, 5).map(Const)),
    lambda sub: st.one_of(
        st.tuples(st.sampled_from(["+", "-", "*"]), sub, sub).map(lambda t: Binary(*t)),
        st.tuples(st.sampled_from(["/", "mod"]), sub, st.sampled_from([-3, -2, 2, 3, 7])).map(
            lambda t: Binary(t[0], t[1], Const(t[2]))),
        sub.map(Neg),
        st.tuples(sub, sub, sub).map(lambda t: Ite(t[0].lt(t[1]), t[1], t[2])),
        st.tuples(st.lists(st.integers(-20, 20), min_size=1, max_size=6), sub).map(
            lambda t: Lookup(tuple(t[0]), t[1], -1)),
    ), max_leaves=8)


@settings(max_examples=200, deadline=None)
@given(exprs)
def test_bounds_are_sound(e):
    lo, hi = bounds(e, M)
    env = {"x": np.arange(-9, 10)[:, None], "y": np.arange(0, 6)[None, :]}
    v = np.asarray(evaluate(e, env))
    assert lo <= v.min() and v.max() <= hi


def test_printer_is_readable():
    e = Not((X + 1).le(3) & Y.eq(2))
    assert format_expr(e) == "!(x + 1 <= 3 & y = 2)"
    text = format_model(M)
    assert "state x : -9..9" in text and "invariant ok := TRUE" in text


def test_cone_keeps_what_init_next_and_invariants_read():
    """An observable define (read by no transition or invariant) is left out; what the property reads, through
    defines, stays; a model with nothing to drop is returned as it is."""
    p, k = Var("p"), Var("k")
    m = Model("cone", {"p": IntType(0, 3)}, inputs={"k": IntType(0, 2)},
              defines={"count": Lookup((1, 0, 2, 0), p, 0), "hit": k.lt(Var("count")),
                       "voxel": Lookup((7, 8, 9), Var("count") + k, 0), "succ": Ite(p.lt(3), p + 1, p)},
              init={"p": (Const(0),)}, next={"p": (Var("succ"),)}, invariants={"ok": Not(Var("hit"))}).validate()
    c = m.cone().validate()
    assert set(c.defines) == {"count", "hit", "succ"}
    assert m.defines["voxel"] is not None and c.state == m.state and c.inputs == m.inputs
    assert c.cone() is c
