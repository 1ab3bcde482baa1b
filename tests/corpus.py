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


# ------------------------------------------------ edge cases of representation (issue 8)
# Single-valued variables (NuSMV stores one as a constant), and values at and beyond 2**31
# (NuSMV 2.5.4 integers are 32-bit). A backend may refuse a model only where REFUSALS says so,
# and only with ModelNotSupported (a capability message, never a verdict).

BIG = 3 * 10**9


def single_valued_unsafe() -> Model:
    # p is always 3 (range 3..3); x counts 0..5; x + p = 6 first at x = 3, step 3 -> length 4
    return Model("single_valued_unsafe", {"p": IntType(3, 3), "x": IntType(0, 5)},
                 init={"p": (Const(3),), "x": (Const(0),)},
                 next={"p": (p,), "x": (Ite(x.lt(5), x + 1, x),)},
                 invariants={"not_six": (x + p).ne(6)})


def single_state_safe() -> Model:
    # one state (s = 0, range 0..0, an enum with one value beside it): s = 0 holds forever
    m = Var("m")
    return Model("single_state_safe", {"s": IntType(0, 0), "m": EnumType(("only",))},
                 init={"s": (Const(0),), "m": (Const(0),)}, next={"s": (Var("s"),), "m": (m,)},
                 invariants={"zero": (Var("s") + m).eq(0)})


def single_state_input_unsafe() -> Model:
    # one state s = 7 (range 7..7); the input d in 0..3 reaches s + d = 10 at once -> length 1
    s = Var("s")
    return Model("single_state_input_unsafe", {"s": IntType(7, 7)}, inputs={"d": IntType(0, 3)},
                 init={"s": (Const(7),)}, next={"s": (Const(7),)},
                 invariants={"not_ten": (s + d).ne(10)})


def big_lookup_unsafe() -> Model:
    # p = 0, 1, 2, ... 5 then stays; val = table[p]: 0, 2**31 - 1, 2**31, 3e9, -3e9, 5.
    # val > -2e9 first fails at p = 4 (val = -3e9), step 4 -> length 5 (2**31 and 3e9 pass)
    table = (0, 2**31 - 1, 2**31, BIG, -BIG, 5)
    return Model("big_lookup_unsafe", {"p": IntType(0, 5)}, defines={"val": Lookup(table, p, -BIG)},
                 init={"p": (Const(0),)}, next={"p": (Ite(p.lt(5), p + 1, p),)},
                 invariants={"above": Var("val").gt(-2 * 10**9)})


def big_lookup_safe() -> Model:
    # p cycles 0..4; val + p is 2**31, -2**31 + 1, BIG + 2, -BIG + 3, 11: never 12
    table = (2**31, -2**31, BIG, -BIG, 7)
    return Model("big_lookup_safe", {"p": IntType(0, 4)}, defines={"val": Lookup(table, p, BIG)},
                 init={"p": (Const(0),)}, next={"p": (Case(((p.eq(4), Const(0)),), p + 1),)},
                 invariants={"not_twelve": (Var("val") + p).ne(12)})


def scaled_unsafe() -> Model:
    # x counts 0..5; x * 1e9 < 3.5e9 first fails at x = 4 -> length 5 (4e9 and 5e9 exceed 2**31)
    return Model("scaled_unsafe", {"x": IntType(0, 5)}, init={"x": (Const(0),)},
                 next={"x": (Ite(x.lt(5), x + 1, x),)},
                 invariants={"small": (x * 10**9).lt(3_500_000_000)})


def shifted_range_unsafe() -> Model:
    # x counts BIG .. BIG + 10 (a range far beyond 2**31, 11 values): x = BIG + 6 at step 6 -> length 7
    return Model("shifted_range_unsafe", {"x": IntType(BIG, BIG + 10)}, init={"x": (Const(BIG),)},
                 next={"x": (Ite(x.lt(BIG + 10), x + 1, x),)},
                 invariants={"not_six": x.ne(BIG + 6)})


def huge_range_unsafe() -> Model:
    # x in -2**40..2**40, from -2**40 in steps of 2**35 (65 values reachable): 0 at step 32 -> length 33
    return Model("huge_range_unsafe", {"x": IntType(-2**40, 2**40)}, init={"x": (Const(-2**40),)},
                 next={"x": (Ite(x.lt(2**40), x + 2**35, x),)},
                 invariants={"nonzero": x.ne(0)})


CORPUS += [
    ("single_valued_unsafe", single_valued_unsafe, Verdict.UNSAFE, 4),
    ("single_state_safe", single_state_safe, Verdict.SAFE, None),
    ("single_state_input_unsafe", single_state_input_unsafe, Verdict.UNSAFE, 1),
    ("big_lookup_unsafe", big_lookup_unsafe, Verdict.UNSAFE, 5),
    ("big_lookup_safe", big_lookup_safe, Verdict.SAFE, None),
    ("scaled_unsafe", scaled_unsafe, Verdict.UNSAFE, 5),
    ("shifted_range_unsafe", shifted_range_unsafe, Verdict.UNSAFE, 7),
    ("huge_range_unsafe", huge_range_unsafe, Verdict.UNSAFE, 33),
]

#: model -> backends that may refuse it (ModelNotSupported): 2**41 values do not shift into 32 bits
REFUSALS = {"huge_range_unsafe": {"nusmv", "nuxmv"}}
