"""Models with known answers, run against every available backend.

Each entry: (name, model builder, expected verdict, shortest counterexample length
or None). The answers were worked out by hand and are noted beside each model.
"""

from __future__ import annotations

from voxcegar.core.model import (TRUE, And, Binary, BoolType, Case, Const, EnumType, Ite, IntType,
                                 Lookup, Model, Not, Or, Var)
from voxcegar.core.result import Verdict

x, y, p, d = Var("x"), Var("y"), Var("p"), Var("d")


def counter_unsafe() -> Model:
    # x = 0, 1, 2, ... ; x = 7 first at step 7 -> length 8
    return Model("counter_unsafe", {"x": IntType(0, 10)}, init={"x": (Const(0),)},
                 next={"x": (Ite(x.lt(10), x + 1, x),)}, invariants={"not_seven": x.ne(7)})


def counter_safe() -> Model:
    # x saturates at 10 and never reaches 11 (the range allows it)
    return Model("counter_safe", {"x": IntType(0, 11)}, init={"x": (Const(0),)},
                 next={"x": (Ite(x.lt(10), x + 1, x),)}, invariants={"below_eleven": x.le(10)})


def choice_unsafe() -> Model:
    # x += 1 or 2 (nondeterministic); 9 needs 5 steps (2+2+2+2+1) -> length 6
    return Model("choice_unsafe", {"x": IntType(0, 15)}, init={"x": (Const(0),)},
                 next={"x": (Ite(x.lt(14), x + 1, x), Ite(x.lt(14), x + 2, x))},
                 invariants={"not_nine": x.ne(9)})


def input_unsafe() -> Model:
    # p = 0..5 then stays; input d in -2..2; p + d = 7 first possible at p = 5 -> length 6
    return Model("input_unsafe", {"p": IntType(0, 5)}, inputs={"d": IntType(-2, 2)},
                 defines={"probe": p + d},
                 init={"p": (Const(0),)}, next={"p": (Ite(p.lt(5), p + 1, p),)},
                 invariants={"probe_ok": Var("probe").ne(7)})


def division_unsafe() -> Model:
    # SMV semantics: -7 / 2 = -3 and -7 mod 2 = -1 (truncation), so step 0 violates -> length 1.
    # With floor division (-4, 1) it would be safe up to x = -1 ... a backend that floors fails here.
    inv = Not(And((Binary("/", x, Const(2)).eq(-3), Binary("mod", x, Const(2)).eq(-1))))
    return Model("division_unsafe", {"x": IntType(-7, 7)}, init={"x": (Const(-7),)},
                 next={"x": (Ite(x.lt(7), x + 1, x),)}, invariants={"trunc": inv})


def division_safe() -> Model:
    # x / 3 for x in -7..7 is in -2..2 with truncation (floor would give -3 at x = -7)
    return Model("division_safe", {"x": IntType(-7, 7)}, init={"x": (Const(-7),)},
                 next={"x": (Ite(x.lt(7), x + 1, x),)},
                 invariants={"trunc3": Binary("/", x, Const(3)).ge(-2)})


def lookup_safe() -> Model:
    # p walks a table that never holds 5; out-of-range default 9 is never read
    table = (0, 3, 1, 4, 1, 6, 2, 6, 5 + 2, 3)
    return Model("lookup_safe", {"p": IntType(0, 9)}, init={"p": (Const(0),)},
                 defines={"val": Lookup(table, p, 9)},
                 next={"p": (Case(((p.eq(9), Const(0)),), p + 1),)},
                 invariants={"no_five": Var("val").ne(5)})


def enum_unsafe() -> Model:
    # idle -> run (flag := !flag each step) -> stop; stop & flag first at step 3 -> length 4
    m = Var("mode")
    f = Var("flag")
    return Model("enum_unsafe", {"mode": EnumType(("idle", "run", "stop")), "flag": BoolType()},
                 init={"mode": (Const(0),), "flag": (Const(False),)},
                 next={"mode": (Case(((m.eq(0), Const(1)), (m.eq(1), Const(2))), m),
                                Case(((m.eq(1), Const(1)),), m)),
                       "flag": (Not(f),)},
                 invariants={"stop_unflagged": Not(And((m.eq(2), f)))})


def modular_safe() -> Model:
    # x = t mod 8, y = 3t mod 8; x = 3 forces y = 1, so (3, 5) is unreachable.
    # Not 1-inductive: needs a simple path of 8 states for k-induction.
    return Model("modular_safe", {"x": IntType(0, 7), "y": IntType(0, 7)},
                 init={"x": (Const(0),), "y": (Const(0),)},
                 next={"x": (Binary("mod", x + 1, Const(8)),), "y": (Binary("mod", y + 3, Const(8)),)},
                 invariants={"not_3_5": Or((x.ne(3), y.ne(5)))})


def two_invariants_unsafe() -> Model:
    # first violation: x = 4 breaks "small" at step 4 (the other breaks at 6) -> length 5
    return Model("two_invariants_unsafe", {"x": IntType(0, 9)}, init={"x": (Const(0),)},
                 next={"x": (Ite(x.lt(9), x + 1, x),)},
                 invariants={"not_six": x.ne(6), "small": x.lt(4)})


def trivially_safe() -> Model:
    return Model("trivially_safe", {"x": BoolType()}, init={"x": (Const(False),)},
                 next={"x": (Var("x"),)}, invariants={"ok": TRUE})


CORPUS = [
    ("counter_unsafe", counter_unsafe, Verdict.UNSAFE, 8),
    ("counter_safe", counter_safe, Verdict.SAFE, None),
    ("choice_unsafe", choice_unsafe, Verdict.UNSAFE, 6),
    ("input_unsafe", input_unsafe, Verdict.UNSAFE, 6),
    ("division_unsafe", division_unsafe, Verdict.UNSAFE, 1),
    ("division_safe", division_safe, Verdict.SAFE, None),
    ("lookup_safe", lookup_safe, Verdict.SAFE, None),
    ("enum_unsafe", enum_unsafe, Verdict.UNSAFE, 4),
    ("modular_safe", modular_safe, Verdict.SAFE, None),
    ("two_invariants_unsafe", two_invariants_unsafe, Verdict.UNSAFE, 5),
    ("trivially_safe", trivially_safe, Verdict.SAFE, None),
]


def input_driven_next_unsafe() -> Model:
    # p advances only when the input d is 1: p = 3 first at step 3 -> length 4
    return Model("input_driven_next_unsafe", {"p": IntType(0, 5)}, inputs={"d": IntType(0, 1)},
                 init={"p": (Const(0),)}, next={"p": (Case(((p.lt(5), p + d),), p),)},
                 invariants={"not_three": p.ne(3)})


CORPUS.append(("input_driven_next_unsafe", input_driven_next_unsafe, Verdict.UNSAFE, 4))
