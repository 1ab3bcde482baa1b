"""The reference interpreter of behaviour trees: BehaviorTree.CPP v4, tick by tick, written apart from the compiler.

One class per node type with ``tick()`` / ``halt()`` and the status fields of the C++ source
(``src/controls/*.cpp``, ``src/decorators/*.cpp``, ``src/tree_node.cpp`` for ``executeTick`` with the
pre/post-condition scripts, ``control_node.cpp`` / ``decorator_node.cpp`` for halting), and
docs/behaviour.md for what voxcegar abstracts: motions move the robot one pose per tick, outcome leaves return
what ``[behaviour.outcomes]`` says, time expires at a nondeterministic tick.

Every nondeterministic choice (an ``"any"`` outcome, a protective stop under ``motion_failure = "anywhere"``,
a timer's expiry) is asked of an :class:`Oracle`, so the same interpreter runs random executions
(:class:`RandomOracle`) and enumerates every execution by depth-first search over choice sequences, replaying
each from the start (:func:`executions`) or from a saved state (:func:`tick_successors`).

The observable (the contract of issue 12): a tick is (its leaf events ``((path, status), ...)`` in tick order,
the robot position after it, rounded to 1e-9 m); an execution is its ticks up to the one in which the root
returns SUCCESS or FAILURE (or SKIPPED), with that status (None when cut at the bound). :func:`first_difference`
compares two systems' executions up to a bound, positions within 1e-8 m (:class:`Snap`); :func:`is_run` checks
one long run.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Hashable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from voxcegar.core.behaviour.script import Script, Value, parse_script
from voxcegar.core.behaviour.tree import BehaviourError, BtNode
from voxcegar.core.motion import sample_polyline

if TYPE_CHECKING:  # the front end's spec (H1); only its fields are read here
    from voxcegar.core.behaviour.spec import BehaviourSpec

IDLE, RUNNING, SUCCESS, FAILURE, SKIPPED = "IDLE", "RUNNING", "SUCCESS", "FAILURE", "SKIPPED"
COMPLETED = (SUCCESS, FAILURE)
#: a loop inside one tick (Repeat / RetryUntilSuccessful) longer than this never returns
MAX_LOOP = 2000

Event = tuple[str, str]                                # (node path, status)
Tick = tuple[tuple[Event, ...], tuple[float, ...]]     # (leaf events in order, position (3,) rounded to 1e-9 m)
Execution = tuple[tuple[Tick, ...], str | None]        # (ticks, the root's final status or None: cut at the bound)


class NeverEnds(Exception):
    """A tick that would never return: a guard only, since the wake-up of Repeat / RetryUntilSuccessful ends a
    tick at every instant cycle (docs/behaviour.md "Wake-up"), so no supported tree loops inside one tick."""


class Oracle(Protocol):
    def choose(self, n: int, why: str) -> int:
        """One of ``0 .. n-1``; ``why`` says what is chosen (for traces)."""
        ...


class RandomOracle:
    """Uniform random choices from a numpy Generator."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def choose(self, n: int, why: str) -> int:  # noqa: ARG002 (the Oracle protocol)
        return int(self.rng.integers(n))


class ReplayOracle:
    """Replays ``prefix``, then chooses 0; records every choice as (chosen, of n) in ``taken``."""

    def __init__(self, prefix: list[int]) -> None:
        self.prefix = prefix
        self.taken: list[tuple[int, int]] = []

    def choose(self, n: int, why: str) -> int:
        i = len(self.taken)
        c = self.prefix[i] if i < len(self.prefix) else 0
        if c >= n:
            raise AssertionError(f"replay diverged at choice {i} ({why}): {c} of {n}")
        self.taken.append((c, n))
        return c

    def next_prefix(self) -> list[int] | None:
        """The next choice sequence in depth-first order (the last choice with an untried option, bumped), or
        None when every sequence has been tried."""
        for i in range(len(self.taken) - 1, -1, -1):
            c, n = self.taken[i]
            if c + 1 < n:
                return [t for t, _ in self.taken[:i]] + [c + 1]
        return None


# -- the context every node sees -----------------------------------------------------------------------------

_POINTER = re.compile(r"^\s*\{(.+)\}\s*$")


@dataclass
class Ctx:
    """What a tick runs on: the spec, the blackboard, the robot's configuration (D,), the oracle, the events."""

    spec: BehaviourSpec
    bb: dict[str, Value] = field(default_factory=dict)
    config: np.ndarray = field(default_factory=lambda: np.zeros(3))
    oracle: Oracle | None = None
    events: list[Event] = field(default_factory=list)
    mover: str | None = None      # the motion that moved the robot in this tick
    loops: int = 0                # loop iterations in this tick

    def choose(self, n: int, why: str) -> int:
        assert self.oracle is not None
        return self.oracle.choose(n, why)

    def run(self, script: Script) -> Value | None:
        value, self.bb = script.run(self.bb)
        return value

    def test(self, script: Script) -> bool:
        """A condition script's value (``cast<bool>()`` in the C++; this subset is typed: a bool)."""
        value = self.run(script)
        if not isinstance(value, bool):
            raise BehaviourError(script.file, script.line, f"script {script.code!r}: gives {value!r}, not a bool")
        return value

    def loop(self, bt: BtNode) -> None:
        self.loops += 1
        if self.loops > MAX_LOOP:
            raise NeverEnds(f"{bt.path}: {MAX_LOOP} loop iterations in one tick")


def _error(bt: BtNode, message: str) -> BehaviourError:
    return BehaviourError(bt.file, bt.line, f"{bt.kind} {bt.path!r}: {message}")


def _key(v: Any) -> Hashable:
    """A hashable form of a field that keeps bool, int and str apart (True == 1 in Python)."""
    if isinstance(v, (bool, int, float, str)) or v is None:
        return (type(v).__name__, v)
    if isinstance(v, (tuple, list, frozenset, set)):
        items = sorted(v) if isinstance(v, (set, frozenset)) else v
        return ("seq", tuple(_key(x) for x in items))
    raise TypeError(f"unhashable state field {v!r}")


# -- TreeNode: executeTick with the pre/post conditions (src/tree_node.cpp) ------------------------------------

_PRE = ("_failureIf", "_successIf", "_skipIf", "_while")       # PreCond order
_POST = ("_onHalted", "_onFailure", "_onSuccess", "_post")     # PostCond order


class Node:
    """TreeNode: a status, the pre/post scripts, ``execute_tick`` as ``TreeNode::executeTick``."""

    leaf = False
    #: the instance fields that make up this node's memory besides its status (saved and restored)
    fields: tuple[str, ...] = ()

    def __init__(self, bt: BtNode, ctx: Ctx, children: list[Node]) -> None:
        self.bt, self.ctx, self.children = bt, ctx, children
        self.status = IDLE
        self.pre = [(k, parse_script(bt.attrs[k], bt.file, bt.line)) for k in _PRE if k in bt.attrs]
        self.post = {k: parse_script(bt.attrs[k], bt.file, bt.line) for k in _POST if k in bt.attrs}
        self.check()

    def check(self) -> None:
        """Structure errors found when the tree is built (the C++ throws them at the first tick)."""

    # ports
    def raw(self, name: str, default: str | None = None) -> str:
        v = self.bt.attrs.get(name, default)
        if v is None:
            raise _error(self.bt, f"missing port {name!r}")
        return v

    def port(self, name: str, default: str | None = None) -> Value:
        """The port's value: a literal string, or the blackboard entry ``{x}`` names."""
        raw = self.raw(name, default)
        m = _POINTER.match(raw)
        if m is None:
            return raw
        key = m.group(1).strip()
        if key not in self.ctx.bb:
            raise _error(self.bt, f"port {name}={raw!r} reads the unset entry {key!r}")
        return self.ctx.bb[key]

    def int_port(self, name: str, default: str | None = None) -> int:
        v = self.port(name, default)
        if isinstance(v, bool):
            raise _error(self.bt, f"port {name} needs an int, got {v!r}")
        try:
            return int(v)
        except ValueError:
            raise _error(self.bt, f"port {name} needs an int, got {v!r}") from None

    def bool_port(self, name: str, default: str) -> bool:
        v = self.port(name, default)
        if isinstance(v, bool):
            return v
        if str(v).strip().lower() in ("true", "1"):
            return True
        if str(v).strip().lower() in ("false", "0"):
            return False
        raise _error(self.bt, f"port {name} needs true or false, got {v!r}")

    # state
    def save(self) -> Hashable:
        return (self.status,) + tuple(_key(getattr(self, f)) for f in self.fields)

    def load(self, state: Any) -> None:
        self.status = state[0]
        for f, (kind, v) in zip(self.fields, state[1:], strict=True):
            setattr(self, f, _unkey(kind, v))

    # TreeNode
    def execute_tick(self) -> str:
        pre = self.check_preconditions()
        new = pre if pre is not None else self.tick()
        if new == IDLE:
            raise _error(self.bt, "tick() returned IDLE")  # LogicError in the C++
        if new in COMPLETED:
            self.check_postconditions(new)
        # preserve the IDLE state if skipped, but communicate SKIPPED to the parent
        if new != SKIPPED:
            self.status = new
        if self.leaf:
            self.ctx.events.append((self.bt.path, new))
        return new

    def check_preconditions(self) -> str | None:
        for kind, script in self.pre:
            if self.status in (IDLE, SKIPPED):
                if self.ctx.test(script):
                    if kind == "_failureIf":
                        return FAILURE
                    if kind == "_successIf":
                        return SUCCESS
                    if kind == "_skipIf":
                        return SKIPPED
                elif kind == "_while":
                    return SKIPPED
            elif self.status == RUNNING and kind == "_while":
                if not self.ctx.test(script):
                    self.halt_node()
                    return SKIPPED
        return None

    def check_postconditions(self, status: str) -> None:
        if status == SUCCESS and "_onSuccess" in self.post:
            self.ctx.run(self.post["_onSuccess"])
        elif status == FAILURE and "_onFailure" in self.post:
            self.ctx.run(self.post["_onFailure"])
        if "_post" in self.post:
            self.ctx.run(self.post["_post"])

    def halt_node(self) -> None:
        self.halt()
        if "_onHalted" in self.post:
            self.ctx.run(self.post["_onHalted"])

    def reset_status(self) -> None:
        self.status = IDLE

    def tick(self) -> str:
        raise NotImplementedError

    def halt(self) -> None:
        self.reset_status()


def _unkey(kind: str, v: Any) -> Any:
    if kind == "seq":
        return tuple(_unkey(k, x) for k, x in v)
    return v


# -- control nodes (src/control_node.cpp, src/controls/*.cpp) --------------------------------------------------

class Control(Node):
    def check(self) -> None:
        if not self.children:
            raise _error(self.bt, "a control node needs children")

    def halt(self) -> None:
        self.reset_children()
        self.reset_status()

    def reset_children(self) -> None:
        for c in self.children:
            if c.status == RUNNING:
                c.halt_node()
            c.reset_status()

    def halt_child(self, i: int) -> None:
        c = self.children[i]
        if c.status == RUNNING:
            c.halt_node()
        c.reset_status()


class Sequence(Control):
    """sequence_node.cpp (synchronous)."""

    fields = ("current", "skipped")

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.current, self.skipped = 0, 0

    def halt(self) -> None:
        self.current, self.skipped = 0, 0
        super().halt()

    def tick(self) -> str:
        n = len(self.children)
        if self.status == IDLE:   # !isStatusActive(status()): IDLE (SKIPPED is never kept as a status)
            self.skipped = 0
        self.status = RUNNING
        while self.current < n:
            s = self.children[self.current].execute_tick()
            if s == RUNNING:
                return RUNNING
            if s == FAILURE:
                self.reset_children()
                self.current = 0
                return FAILURE
            if s == SUCCESS:
                self.current += 1
            elif s == SKIPPED:
                self.current += 1
                self.skipped += 1
        all_skipped = self.skipped == n
        if self.current == n:
            self.reset_children()
            self.current, self.skipped = 0, 0
        return SKIPPED if all_skipped else SUCCESS


class SequenceWithMemory(Control):
    """sequence_with_memory_node.cpp: a failure keeps current_child_idx_; halt() keeps it too.

    A tree built by the factory gives every node the wake-up signal (``Tree::initialize``), so
    ``requiresWakeUp()`` holds: a child that completes in the tick it starts (IDLE before) ends the tick with
    RUNNING, and ``tickWhileRunning`` ticks the root again at once; one root tick is one model step. Repeat and
    RetryUntilSuccessful do the same."""

    fields = ("current", "skipped")

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.current, self.skipped = 0, 0

    def tick(self) -> str:
        n = len(self.children)
        if self.status == IDLE:
            self.skipped = 0
        self.status = RUNNING
        while self.current < n:
            prev = self.children[self.current].status
            s = self.children[self.current].execute_tick()
            if s == RUNNING:
                return RUNNING
            if s == FAILURE:
                for i in range(self.current, n):
                    self.halt_child(i)
                return FAILURE
            if s == SUCCESS:
                self.current += 1
                if prev == IDLE and self.current < n:
                    return RUNNING   # emitWakeUpSignal(): the next child in the next tick
            elif s == SKIPPED:
                self.current += 1
                self.skipped += 1
        all_skipped = self.skipped == n
        if self.current == n:
            self.reset_children()
            self.current, self.skipped = 0, 0
        return SKIPPED if all_skipped else SUCCESS


class Fallback(Control):
    """fallback_node.cpp (synchronous)."""

    fields = ("current", "skipped")

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.current, self.skipped = 0, 0

    def halt(self) -> None:
        self.current, self.skipped = 0, 0
        super().halt()

    def tick(self) -> str:
        n = len(self.children)
        if self.status == IDLE:
            self.skipped = 0
        self.status = RUNNING
        while self.current < n:
            s = self.children[self.current].execute_tick()
            if s == RUNNING:
                return RUNNING
            if s == SUCCESS:
                self.reset_children()
                self.current = 0
                return SUCCESS
            if s == FAILURE:
                self.current += 1
            elif s == SKIPPED:
                self.current += 1
                self.skipped += 1
        all_skipped = self.skipped == n
        if self.current == n:
            self.reset_children()
            self.current, self.skipped = 0, 0
        return SKIPPED if all_skipped else FAILURE


class ReactiveSequence(Control):
    """reactive_sequence.cpp: every child from the first, each tick; a RUNNING child halts all the others."""

    fields = ("running_child",)

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.running_child = -1

    def halt(self) -> None:
        self.running_child = -1
        super().halt()

    def tick(self) -> str:
        all_skipped = True
        if self.status == IDLE:
            self.running_child = -1
        self.status = RUNNING
        for index, child in enumerate(self.children):
            s = child.execute_tick()
            all_skipped &= s == SKIPPED
            if s == RUNNING:
                for i in range(len(self.children)):
                    if i != index:
                        self.halt_child(i)
                if self.running_child == -1:
                    self.running_child = index
                return RUNNING
            if s == FAILURE:
                self.reset_children()
                return FAILURE
            if s == SKIPPED:
                self.halt_child(index)
        self.reset_children()
        return SKIPPED if all_skipped else SUCCESS


class ReactiveFallback(Control):
    """reactive_fallback.cpp."""

    fields = ("running_child",)

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.running_child = -1

    def halt(self) -> None:
        self.running_child = -1
        super().halt()

    def tick(self) -> str:
        all_skipped = True
        if self.status == IDLE:
            self.running_child = -1
        self.status = RUNNING
        for index, child in enumerate(self.children):
            s = child.execute_tick()
            all_skipped &= s == SKIPPED
            if s == RUNNING:
                for i in range(len(self.children)):
                    if i != index:
                        self.halt_child(i)
                if self.running_child == -1:
                    self.running_child = index
                return RUNNING
            if s == SUCCESS:
                self.reset_children()
                return SUCCESS
            if s == SKIPPED:
                self.halt_child(index)
        self.reset_children()
        return SKIPPED if all_skipped else FAILURE


class IfThenElse(Control):
    """if_then_else_node.cpp: the condition once, then the chosen branch until it completes."""

    fields = ("child_idx",)

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.child_idx = 0

    def check(self) -> None:
        if len(self.children) not in (2, 3):
            raise _error(self.bt, f"must have 2 or 3 children, has {len(self.children)}")

    def halt(self) -> None:
        self.child_idx = 0
        super().halt()

    def tick(self) -> str:
        self.status = RUNNING
        if self.child_idx == 0:
            cond = self.children[0].execute_tick()
            if cond == RUNNING:
                return RUNNING
            if cond == SUCCESS:
                self.child_idx = 1
            elif cond == FAILURE:
                if len(self.children) == 3:
                    self.child_idx = 2
                else:
                    return FAILURE
        if self.child_idx > 0:
            s = self.children[self.child_idx].execute_tick()
            if s == RUNNING:
                return RUNNING
            self.reset_children()
            self.child_idx = 0
            return s
        raise _error(self.bt, "the condition returned SKIPPED")  # std::logic_error in the C++


class WhileDoElse(Control):
    """while_do_else_node.cpp: the condition at every tick; the other branch is halted."""

    def check(self) -> None:
        if len(self.children) not in (2, 3):
            raise _error(self.bt, f"must have 2 or 3 children, has {len(self.children)}")

    def tick(self) -> str:
        n = len(self.children)
        self.status = RUNNING
        cond = self.children[0].execute_tick()
        if cond == RUNNING:
            return RUNNING
        status = IDLE
        if cond == SUCCESS:
            if n == 3:
                self.halt_child(2)
            status = self.children[1].execute_tick()
        elif cond == FAILURE:
            if n == 3:
                self.halt_child(1)
                status = self.children[2].execute_tick()
            else:
                status = FAILURE
        if status == RUNNING:
            return RUNNING
        self.reset_children()
        return status   # IDLE after a SKIPPED condition: execute_tick reports it, as the C++ parent would


class Parallel(Control):
    """parallel_node.cpp: success_count (default -1: all), failure_count (default 1)."""

    fields = ("completed", "success_count", "failure_count")

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.completed: tuple[int, ...] = ()
        self.success_count, self.failure_count = 0, 0

    def threshold(self, t: int) -> int:
        return max(len(self.children) + t + 1, 0) if t < 0 else t

    def clear(self) -> None:
        self.completed, self.success_count, self.failure_count = (), 0, 0

    def halt(self) -> None:
        self.clear()
        super().halt()

    def tick(self) -> str:
        success_t = self.int_port("success_count", "-1")
        failure_t = self.int_port("failure_count", "1")
        n = len(self.children)
        if n < self.threshold(success_t):
            raise _error(self.bt, "number of children is less than the success threshold")
        if n < self.threshold(failure_t):
            raise _error(self.bt, "number of children is less than the failure threshold")
        self.status = RUNNING
        skipped = 0
        for i, child in enumerate(self.children):
            if i not in self.completed:
                s = child.execute_tick()
                if s == SKIPPED:
                    skipped += 1
                elif s == SUCCESS:
                    self.completed += (i,)
                    self.success_count += 1
                elif s == FAILURE:
                    self.completed += (i,)
                    self.failure_count += 1
            required = self.threshold(success_t)
            if self.success_count >= required or (success_t < 0 and self.success_count + skipped >= required):
                self.clear()
                self.reset_children()
                return SUCCESS
            if n - self.failure_count < required or self.failure_count == self.threshold(failure_t):
                self.clear()
                self.reset_children()
                return FAILURE
        return SKIPPED if skipped == n else RUNNING


class ParallelAll(Control):
    """parallel_all_node.cpp: every child to completion; FAILURE if at least max_failures (default 1) failed."""

    fields = ("completed", "failure_count")

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.completed: tuple[int, ...] = ()
        self.failure_count = 0

    def halt(self) -> None:
        self.completed, self.failure_count = (), 0
        super().halt()

    def tick(self) -> str:
        t = self.int_port("max_failures", "1")
        n = len(self.children)
        threshold = max(n + t + 1, 0) if t < 0 else t
        if n < threshold:
            raise _error(self.bt, "number of children is less than max_failures")
        self.status = RUNNING
        skipped = 0
        for i, child in enumerate(self.children):
            if i in self.completed:
                continue
            s = child.execute_tick()
            if s == SUCCESS:
                self.completed += (i,)
            elif s == FAILURE:
                self.completed += (i,)
                self.failure_count += 1
            elif s == SKIPPED:
                skipped += 1
        if skipped == n:
            return SKIPPED
        if skipped + len(self.completed) >= n:
            for i in range(n):
                self.halt_child(i)
            self.completed = ()
            status = FAILURE if self.failure_count >= threshold else SUCCESS
            self.failure_count = 0
            return status
        return RUNNING


_INT = re.compile(r"^-?[0-9]+$")
_REAL = re.compile(r"^-?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?$")


def _string_equal(a: str, b: str) -> bool:
    """details::CheckStringEquality (switch_node.cpp): as strings, else as ints, else as reals within float eps."""
    if a == b:
        return True
    if _INT.match(a) and _INT.match(b) and int(a) == int(b):
        return True
    return bool(_REAL.match(a) and _REAL.match(b) and abs(float(a) - float(b)) <= float(np.finfo(np.float32).eps))


def _as_string(v: Value) -> str:
    """A blackboard value as ``getInput<std::string>`` gives it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


class Switch(Control):
    """switch_node.h: the child whose case_i matches ``variable`` (else the last, the default)."""

    fields = ("running_child",)

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.running_child = -1
        self.cases = int(self.bt.kind[len("Switch"):])

    def check(self) -> None:
        cases = int(self.bt.kind[len("Switch"):])
        if len(self.children) != cases + 1:
            raise _error(self.bt, f"needs {cases + 1} children (the cases and the default), has {len(self.children)}")

    def halt(self) -> None:
        self.running_child = -1
        super().halt()

    def tick(self) -> str:
        match = self.cases
        variable = _as_string(self.port("variable"))
        for i in range(self.cases):
            if f"case_{i + 1}" in self.bt.attrs and _string_equal(variable, _as_string(self.port(f"case_{i + 1}"))):
                match = i
                break
        if self.running_child != -1 and self.running_child != match:
            self.halt_child(self.running_child)
        s = self.children[match].execute_tick()
        if s == SKIPPED:
            self.running_child = -1
            return SKIPPED
        if s == RUNNING:
            self.running_child = match
        else:
            self.reset_children()
            self.running_child = -1
        return s


# -- decorators (src/decorator_node.cpp, src/decorators/*.cpp, include/behaviortree_cpp/decorators/*.h) ------

class Decorator(Node):
    def check(self) -> None:
        if len(self.children) != 1:
            raise _error(self.bt, f"a decorator needs exactly one child, has {len(self.children)}")

    @property
    def child(self) -> Node:
        return self.children[0]

    def halt(self) -> None:
        self.reset_child()
        self.reset_status()

    def reset_child(self) -> None:
        if self.child.status == RUNNING:
            self.child.halt_node()
        self.child.reset_status()

    def execute_tick(self) -> str:
        status = super().execute_tick()
        if self.child.status in COMPLETED:
            self.child.reset_status()
        return status


class Inverter(Decorator):
    def tick(self) -> str:
        self.status = RUNNING
        s = self.child.execute_tick()
        if s == SUCCESS:
            self.reset_child()
            return FAILURE
        if s == FAILURE:
            self.reset_child()
            return SUCCESS
        return s


class ForceSuccess(Decorator):
    def tick(self) -> str:
        self.status = RUNNING
        s = self.child.execute_tick()
        if s in COMPLETED:
            self.reset_child()
            return SUCCESS
        return s


class ForceFailure(Decorator):
    def tick(self) -> str:
        self.status = RUNNING
        s = self.child.execute_tick()
        if s in COMPLETED:
            self.reset_child()
            return FAILURE
        return s


class KeepRunningUntilFailure(Decorator):
    def tick(self) -> str:
        self.status = RUNNING
        s = self.child.execute_tick()
        if s == FAILURE:
            self.reset_child()
            return FAILURE
        if s == SUCCESS:
            self.reset_child()
            return RUNNING
        return RUNNING   # RUNNING, or SKIPPED: `return status()`, which is RUNNING here


class Repeat(Decorator):
    """repeat_node.cpp: num_cycles successes (-1: forever); a failure resets the count."""

    fields = ("repeat_count",)

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.repeat_count = 0

    def halt(self) -> None:
        self.repeat_count = 0
        super().halt()

    def tick(self) -> str:
        cycles = self.int_port("num_cycles")
        do_loop = self.repeat_count < cycles or cycles == -1
        self.status = RUNNING
        while do_loop:
            self.ctx.loop(self.bt)
            prev = self.child.status
            s = self.child.execute_tick()
            if s == SUCCESS:
                # under -1 the count is never compared (and the C++ int would overflow): not kept, so that
                # equal futures are equal states
                self.repeat_count += cycles != -1
                do_loop = self.repeat_count < cycles or cycles == -1
                self.reset_child()
                if prev == IDLE and do_loop:
                    return RUNNING   # emitWakeUpSignal(): the next cycle in the next tick
            elif s == FAILURE:
                self.repeat_count = 0
                self.reset_child()
                return FAILURE
            elif s == RUNNING:
                return RUNNING
            elif s == SKIPPED:
                self.reset_child()
                return SKIPPED
        self.repeat_count = 0
        return SUCCESS


class RetryUntilSuccessful(Decorator):
    """retry_node.cpp: num_attempts failures (-1: forever); a success resets the count."""

    fields = ("try_count",)

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.try_count = 0

    def halt(self) -> None:
        self.try_count = 0
        super().halt()

    def tick(self) -> str:
        attempts = self.int_port("num_attempts")
        do_loop = self.try_count < attempts or attempts == -1
        self.status = RUNNING
        while do_loop:
            self.ctx.loop(self.bt)
            prev = self.child.status
            s = self.child.execute_tick()
            if s == SUCCESS:
                self.try_count = 0
                self.reset_child()
                return SUCCESS
            if s == FAILURE:
                self.try_count += attempts != -1   # under -1 never compared, as Repeat's count
                attempts = self.int_port("num_attempts")   # refreshed: a child may change it
                do_loop = self.try_count < attempts or attempts == -1
                self.reset_child()
                if prev == IDLE and do_loop:
                    return RUNNING   # emitWakeUpSignal(): the next attempt in the next tick
            elif s == RUNNING:
                return RUNNING
            elif s == SKIPPED:
                self.reset_child()
                return SKIPPED
        self.try_count = 0
        return FAILURE


class RunOnce(Decorator):
    """run_once_node.h: ticks the child to completion once; then SKIPPED (then_skip, default) or that status."""

    fields = ("already_ticked", "returned_status")

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.already_ticked, self.returned_status = False, IDLE

    def tick(self) -> str:
        skip = self.bool_port("then_skip", "true")
        if self.already_ticked:
            return SKIPPED if skip else self.returned_status
        self.status = RUNNING
        s = self.child.execute_tick()
        if s in COMPLETED:
            self.already_ticked, self.returned_status = True, s
            self.reset_child()
        return s


class Precondition(Decorator):
    """script_precondition.h: ``if`` is checked until the child starts; false gives ``else`` (FAILURE)."""

    fields = ("children_running",)

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.children_running = False
        self.script = parse_script(self.raw("if"), self.bt.file, self.bt.line)

    def tick(self) -> str:
        else_status = str(self.port("else", FAILURE)).strip().upper()
        if else_status not in (SUCCESS, FAILURE, SKIPPED, RUNNING):
            raise _error(self.bt, f"else={else_status!r} is not a status")
        if not self.children_running:
            self.children_running = self.ctx.test(self.script)
        if not self.children_running:
            return else_status
        s = self.child.execute_tick()
        if s in COMPLETED:
            self.reset_child()
            self.children_running = False
        return s


class Delay(Decorator):
    """delay_node.cpp: RUNNING until the timer fires (never in the tick it starts: a choice at each later tick),
    then the child."""

    fields = ("started", "complete")

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.started, self.complete = False, False

    def halt(self) -> None:
        self.started = False
        self.complete = False   # the timer is cancelled; a new start re-arms it
        super().halt()

    def tick(self) -> str:
        self.int_port("delay_msec")
        if not self.started:
            self.started, self.complete = True, False
            self.status = RUNNING
        elif not self.complete:
            self.complete = self.ctx.choose(2, f"{self.bt.path}: the delay expires") == 1
        if self.complete:
            s = self.child.execute_tick()
            if s in COMPLETED:
                self.started = False
                self.complete = False
                self.reset_child()
            return s
        return RUNNING


class Timeout(Decorator):
    """timeout_node.cpp: the child; if it is still RUNNING when the timer fires (at a later tick, a choice), it
    is halted and the node returns FAILURE; fired while the child is not RUNNING, the timer is spent. msec = 0
    arms no timer."""

    fields = ("started", "armed")

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.started, self.armed = False, False

    def halt(self) -> None:
        self.started, self.armed = False, False
        super().halt()

    def tick(self) -> str:
        msec = self.int_port("msec")
        child_halted = False
        if not self.started:
            self.started = True
            self.status = RUNNING
            self.armed = msec > 0
        elif self.armed and self.ctx.choose(2, f"{self.bt.path}: the timer fires") == 1:
            # the timer thread fired since the last tick: it halts the child if it is RUNNING; either way the
            # timer is spent
            self.armed = False
            if self.child.status == RUNNING:
                child_halted = True
                self.reset_child()
        if child_halted:
            self.started = False
            return FAILURE
        s = self.child.execute_tick()
        if s in COMPLETED:
            self.started, self.armed = False, False
            self.reset_child()
        return s


class SubTree(Decorator):
    """subtree_node.cpp, a pass-through. Its literal ports (the front end's ``_init``) are written into the
    blackboard once, here, as the tree is built: ``XMLParser::PImpl::recursivelyCreateSubtree`` calls
    ``new_bb->set(attr_name, value)`` when it creates the SubTree, and ``SubTreeNode::tick`` never writes them."""

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        code = self.bt.attrs.get("_init")
        if code:
            self.ctx.run(parse_script(code, self.bt.file, self.bt.line))

    def tick(self) -> str:
        if self.status == IDLE:
            self.status = RUNNING
        s = self.child.execute_tick()
        if s in COMPLETED:
            self.reset_child()
        return s


# -- leaves ---------------------------------------------------------------------------------------------------

class Leaf(Node):
    leaf = True

    def check(self) -> None:
        if self.children:
            raise _error(self.bt, f"a leaf has no children, has {len(self.children)}")


class AlwaysSuccess(Leaf):
    def tick(self) -> str:
        return SUCCESS


class AlwaysFailure(Leaf):
    def tick(self) -> str:
        return FAILURE


class Outcome(Leaf):
    """A ``[behaviour.outcomes]`` leaf: SUCCESS, FAILURE, or either, freshly at every tick."""

    def tick(self) -> str:
        o = self.ctx.spec.outcomes[self.bt.kind]
        if o == "success":
            return SUCCESS
        if o == "failure":
            return FAILURE
        return (SUCCESS, FAILURE)[self.ctx.choose(2, f"{self.bt.path}: the outcome")]


class ScriptNode(Leaf):
    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.script = parse_script(self.raw("code"), self.bt.file, self.bt.line)

    def tick(self) -> str:
        self.ctx.run(self.script)
        return SUCCESS


class ScriptCondition(Leaf):
    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.script = parse_script(self.raw("code"), self.bt.file, self.bt.line)

    def tick(self) -> str:
        return SUCCESS if self.ctx.test(self.script) else FAILURE


class SetBlackboard(Leaf):
    """set_blackboard_node.h: ``value`` (a literal string, or ``{src}`` copied) into ``output_key``; a string
    into an entry of another type is converted to that type."""

    def tick(self) -> str:
        key = str(self.port("output_key"))
        raw = self.raw("value")
        m = _POINTER.match(raw)
        if m is not None:
            src = m.group(1).strip()
            if src not in self.ctx.bb:
                raise _error(self.bt, f"value={raw!r} reads the unset entry {src!r}")
            value: Value = self.ctx.bb[src]
        else:
            old = self.ctx.bb.get(key)
            # a new entry: docs/behaviour.md's typed reading (true/false, a decimal integer, else the string);
            # an existing one: converted to its type, as BehaviorTree.CPP converts a string into a typed entry
            value = raw
            if old is None:
                text = raw.strip()
                value = text == "true" if text in ("true", "false") else int(text) if _INT.match(text) else raw
            elif isinstance(old, bool):
                if raw.strip().lower() not in ("true", "false"):
                    raise _error(self.bt, f"value={raw!r} into the bool entry {key!r}")
                value = raw.strip().lower() == "true"
            elif isinstance(old, int):
                if not _INT.match(raw.strip()):
                    raise _error(self.bt, f"value={raw!r} into the int entry {key!r}")
                value = int(raw)
        self.ctx.bb = {**self.ctx.bb, key: value}
        return SUCCESS


class StatefulAction(Leaf):
    """StatefulActionNode (action_node.cpp): onStart when IDLE, onRunning when RUNNING, onHalted on halt."""

    def tick(self) -> str:
        if self.status == IDLE:
            return self.on_start()
        if self.status == RUNNING:
            return self.on_running()
        return self.status

    def halt(self) -> None:
        if self.status == RUNNING:
            self.on_halted()
        self.reset_status()

    def on_start(self) -> str:
        raise NotImplementedError

    def on_running(self) -> str:
        raise NotImplementedError

    def on_halted(self) -> None:
        pass


class Sleep(StatefulAction):
    """sleep_node.cpp: msec <= 0 is SUCCESS at once; else RUNNING until the timer fires (a choice, not in the
    tick it starts)."""

    def on_start(self) -> str:
        return SUCCESS if self.int_port("msec") <= 0 else RUNNING

    def on_running(self) -> str:
        return SUCCESS if self.ctx.choose(2, f"{self.bt.path}: the sleep ends") == 1 else RUNNING


class Motion(StatefulAction):
    """A ``[behaviour.motions]`` node (docs/behaviour.md "Motion nodes"): its path from wherever the robot is
    when it starts; one pose per tick (RUNNING), SUCCESS at the tick after the target; halted, it forgets."""

    fields = ("path", "done")

    def __init__(self, *a: Any) -> None:
        super().__init__(*a)
        self.path: tuple[tuple[float, ...], ...] = ()   # the poses after the start, (k, D)
        self.done = 0                                    # how many of them the robot has reached

    def target(self) -> np.ndarray:
        spec = self.ctx.spec
        port = spec.motions[self.bt.kind].port
        name = self.port(port)
        if not isinstance(name, str) or name not in spec.targets:
            raise _error(self.bt, f"{port}={self.raw(port)!r} names no target ({name!r})")
        return np.asarray(spec.targets[name], dtype=float)

    def stop(self) -> bool:
        """A protective stop, when motion_failure = "anywhere"."""
        return (self.ctx.spec.motion_failure == "anywhere"
                and self.ctx.choose(2, f"{self.bt.path}: a protective stop") == 1)

    def move(self) -> str:
        if self.ctx.mover is not None:
            raise _error(self.bt, f"moves the robot in the tick {self.ctx.mover!r} moved it: two motions at once")
        self.ctx.mover = self.bt.path
        self.done += 1
        self.ctx.config = np.array(self.path[self.done - 1])
        return RUNNING

    def on_start(self) -> str:
        here, target = self.ctx.config, self.target()
        if float(np.linalg.norm(target - here)) <= 1e-9:
            return SUCCESS
        if self.stop():
            return FAILURE
        spec = self.ctx.spec
        poses = spec.sample(np.stack([here, target])) if spec.sample else sample_polyline(
            np.stack([here, target]), spec.step)
        self.path = tuple(tuple(float(x) for x in p) for p in poses[1:])
        self.done = 0
        return self.move()

    def on_running(self) -> str:
        if self.done == len(self.path):
            self.path, self.done = (), 0
            return SUCCESS
        if self.stop():
            self.path, self.done = (), 0
            return FAILURE
        return self.move()

    def on_halted(self) -> None:
        self.path, self.done = (), 0


class SequenceWithMemoryResetOnHalt(SequenceWithMemory):
    """NOT BehaviorTree.CPP: a SequenceWithMemory whose halt() resets its index (BehaviorTree.CPP before commit
    f3a6c429, and the compiler until 37249e7). Only for :data:`VARIANTS`, to diagnose a difference."""

    def halt(self) -> None:
        self.current, self.skipped = 0, 0
        super().halt()


#: named deviations from BehaviorTree.CPP the interpreter can be asked to make (node type -> class)
VARIANTS: dict[str, dict[str, type[Node]]] = {
    "swm-halt-resets": {"SequenceWithMemory": SequenceWithMemoryResetOnHalt},
}

_BUILTIN: dict[str, type[Node]] = {
    "Sequence": Sequence, "SequenceWithMemory": SequenceWithMemory, "ReactiveSequence": ReactiveSequence,
    "Fallback": Fallback, "ReactiveFallback": ReactiveFallback, "IfThenElse": IfThenElse,
    "WhileDoElse": WhileDoElse, "Parallel": Parallel, "ParallelAll": ParallelAll,
    **{f"Switch{i}": Switch for i in range(2, 7)},
    "Inverter": Inverter, "ForceSuccess": ForceSuccess, "ForceFailure": ForceFailure,
    "KeepRunningUntilFailure": KeepRunningUntilFailure, "Repeat": Repeat,
    "RetryUntilSuccessful": RetryUntilSuccessful, "RunOnce": RunOnce, "Precondition": Precondition,
    "Delay": Delay, "Timeout": Timeout, "SubTree": SubTree,
    "AlwaysSuccess": AlwaysSuccess, "AlwaysFailure": AlwaysFailure, "Script": ScriptNode,
    "ScriptCondition": ScriptCondition, "SetBlackboard": SetBlackboard, "Sleep": Sleep,
}


# -- the interpreter --------------------------------------------------------------------------------------------

def _rounded(p: np.ndarray) -> tuple[float, ...]:
    return tuple(float(x) for x in np.round(np.asarray(p, dtype=float), 9))


class Interpreter:
    """One execution of ``spec.tree``: ``tick(oracle)`` as ``Tree::tickRoot`` once; ``state()`` / ``restore()``
    save and restore everything the future depends on (every node's fields, the blackboard, the pose)."""

    def __init__(self, spec: BehaviourSpec, variant: str | Mapping[str, type[Node]] | None = None) -> None:
        self.spec = spec
        changed = VARIANTS[variant] if isinstance(variant, str) else variant or {}
        self.classes = {**_BUILTIN, **changed}
        start = np.asarray(spec.targets[spec.start], dtype=float)
        self.ctx = Ctx(spec, {}, start)
        self.nodes: list[Node] = []
        self.root = self._build(spec.tree)
        self.done: str | None = None     # the root's final status, once it returned one

    def _build(self, bt: BtNode) -> Node:
        children = [self._build(c) for c in bt.children]
        spec = self.spec
        cls = self.classes.get(bt.kind)
        if cls is None:
            cls = (self.classes.get("<motion>", Motion) if bt.kind in spec.motions
                   else self.classes.get("<outcome>", Outcome) if bt.kind in spec.outcomes else None)
        if cls is None:
            raise _error(bt, "unknown node type (not built in, not in [behaviour.motions] or [behaviour.outcomes])")
        node = cls(bt, self.ctx, children)
        self.nodes.append(node)
        return node

    def position(self) -> np.ndarray:
        """(3,) metres: the pose point (an arm's tool point through ``spec.point``)."""
        c = self.ctx.config
        return self.spec.point(c[None])[0] if self.spec.point is not None else c

    def tick(self, oracle: Oracle) -> tuple[Tick, str]:
        """One tick of the root: (its observable, the root's status). NeverEnds if it would never return."""
        if self.done is not None:
            raise AssertionError("the execution has ended")
        ctx = self.ctx
        ctx.oracle, ctx.events, ctx.mover, ctx.loops = oracle, [], None, 0
        status = self.root.execute_tick()
        if status in COMPLETED or status == SKIPPED:
            self.done = status
            self.root.reset_status()
        return (tuple(ctx.events), _rounded(self.position())), status

    def state(self) -> Hashable:
        bb = tuple(sorted((k, type(v).__name__, v) for k, v in self.ctx.bb.items()))
        return (tuple(n.save() for n in self.nodes), bb, tuple(float(x) for x in self.ctx.config), self.done)

    def restore(self, state: Any) -> None:
        nodes, bb, config, done = state
        for n, s in zip(self.nodes, nodes, strict=True):
            n.load(s)
        self.ctx.bb = {k: v for k, _, v in bb}
        self.ctx.config = np.array(config)
        self.done = done


# -- enumeration ------------------------------------------------------------------------------------------------

def choice_runs(run: Callable[[ReplayOracle], Any]) -> Iterator[Any]:
    """``run(oracle)`` for every choice sequence, depth first (each run replays its prefix from the start)."""
    prefix: list[int] | None = []
    while prefix is not None:
        oracle = ReplayOracle(prefix)
        yield run(oracle)
        prefix = oracle.next_prefix()


def executions(spec: BehaviourSpec, k: int) -> set[Execution]:
    """Every execution of at most ``k`` ticks, each replayed from a fresh interpreter (no state merging).
    A tick that never returns ends its execution with the final status ``"NEVER"``."""

    def run(oracle: ReplayOracle) -> Execution:
        interp = Interpreter(spec)
        ticks: list[Tick] = []
        for _ in range(k):
            try:
                obs, status = interp.tick(oracle)
            except NeverEnds:
                return tuple(ticks), "NEVER"
            ticks.append(obs)
            if interp.done is not None:
                return tuple(ticks), status
        return tuple(ticks), None

    return set(choice_runs(run))


def tick_successors(interp: Interpreter, state: Hashable) -> list[tuple[Tick, Hashable, str | None]]:
    """Every tick from ``state``: (observable, the state after it, the root's final status or None), found by
    replaying the tick from ``state`` for every choice sequence. A tick that never returns gives
    (None, state, "NEVER")."""

    def run(oracle: ReplayOracle) -> tuple[Any, Hashable, str | None]:
        interp.restore(state)
        try:
            obs, _ = interp.tick(oracle)
        except NeverEnds:
            return None, state, "NEVER"
        return obs, interp.state(), interp.done

    return list(choice_runs(run))


Label = tuple[Any, str | None]     # (the tick's observable, the root's final status or None)


@dataclass
class Lts:
    """A labelled transition system: ``next(s)`` lists (label, s'); a label with a final status ends the run."""

    start: Hashable
    next: Callable[[Hashable], list[tuple[Label, Hashable]]]


def reference_lts(spec: BehaviourSpec, variant: str | Mapping[str, type[Node]] | None = None) -> Lts:
    """The interpreter's executions as a graph of merged states, expanded on demand (memoised).
    variant: a name in :data:`VARIANTS` (a known deviation from BehaviorTree.CPP), or node type -> class to
    use instead of the built-in one (a mutant), or None."""
    interp = Interpreter(spec, variant)
    memo: dict[Hashable, list[tuple[Label, Hashable]]] = {}

    def nxt(s: Hashable) -> list[tuple[Label, Hashable]]:
        if s not in memo:
            memo[s] = [((obs, final), t) for obs, t, final in tick_successors(interp, s)]
        return memo[s]

    return Lts(interp.state(), nxt)


def language(lts: Lts, k: int) -> set[Execution]:
    """Every execution of at most ``k`` ticks: the label sequences from the start, ending at a final label."""
    out: set[Execution] = set()

    def walk(s: Hashable, ticks: tuple[Any, ...]) -> None:
        if len(ticks) == k:
            out.add((ticks, None))
            return
        for (obs, final), t in lts.next(s):
            if final is None:
                walk(t, ticks + (obs,))
            else:
                out.add((ticks + (obs,) if obs is not None else ticks, final))

    walk(lts.start, ())
    return out


class Snap:
    """Positions within ``tol`` metres of one seen before become that one, so that labels compare exactly.

    The contract rounds positions to 1e-9 m, but a model that merges configurations within 1e-9 keeps one
    representative, which may round to the next 1e-9 (seen: 0.180000001 for 0.18); distinct poses here are
    millimetres apart, so a tolerance of 1e-8 m tells them apart and absorbs the flip."""

    def __init__(self, tol: float = 1e-8) -> None:
        self.tol = tol
        self.cells: dict[tuple[int, ...], list[tuple[float, ...]]] = {}
        self.largest = 0.0   # the largest distance absorbed, metres

    def __call__(self, p: tuple[float, ...]) -> tuple[float, ...]:
        cell = tuple(int(np.floor(x / self.tol)) for x in p)
        for near in self._around(cell):
            for q in self.cells.get(near, ()):
                d = max(abs(x - y) for x, y in zip(p, q, strict=True))
                if d <= self.tol:
                    self.largest = max(self.largest, d)
                    return q
        self.cells.setdefault(cell, []).append(p)
        return p

    @staticmethod
    def _around(cell: tuple[int, ...]) -> Iterator[tuple[int, ...]]:
        if not cell:
            yield ()
            return
        for rest in Snap._around(cell[1:]):
            for d in (-1, 0, 1):
                yield (cell[0] + d,) + rest

    def label(self, label: Label) -> Label:
        obs, final = label
        return ((obs[0], self(obs[1])), final) if obs is not None else label


def first_difference(a: Lts, b: Lts, k: int | None, snap: Snap | None = None) -> str | None:
    """None if ``a`` and ``b`` have the same executions up to ``k`` ticks, else the shortest difference in
    words. Breadth first over pairs of state sets (the subset construction), so merged states cost once.
    k None: no bound, until no new pair of state sets appears (finite systems only): the same executions of
    every length. snap: positions are compared through it (default: a new :class:`Snap` of 1e-8 m)."""
    snap = snap or Snap()
    level: list[tuple[frozenset[Hashable], frozenset[Hashable], tuple[Label, ...]]] = [
        (frozenset([a.start]), frozenset([b.start]), ())]
    seen: set[tuple[frozenset[Hashable], frozenset[Hashable]]] = set()
    depth = 0
    while level and (k is None or depth < k):
        depth += 1
        nxt_level = []
        for sa, sb, prefix in level:
            if (sa, sb) in seen:
                continue
            seen.add((sa, sb))
            la: dict[Label, set[Hashable]] = {}
            lb: dict[Label, set[Hashable]] = {}
            for states, labels, lts in ((sa, la, a), (sb, lb, b)):
                for s in states:
                    for label, t in lts.next(s):
                        labels.setdefault(snap.label(label), set()).add(t)
            if la.keys() != lb.keys():
                only_a = sorted(map(repr, la.keys() - lb.keys()))
                only_b = sorted(map(repr, lb.keys() - la.keys()))
                steps = "".join(f"\n  tick {i + 1}: {lab!r}" for i, lab in enumerate(prefix))
                return (f"after {len(prefix)} ticks:{steps}\n only in the first: {only_a[:4]}"
                        f"\n only in the second: {only_b[:4]}")
            for label, ta in la.items():
                if label[1] is None:
                    nxt_level.append((frozenset(ta), frozenset(lb[label]), prefix + (label,)))
        level = nxt_level
    return None


def is_run(lts: Lts, run: list[Label], tol: float = 0.0) -> float | None:
    """Whether the label sequence ``run`` is a path of ``lts`` from its start: None if not, else the largest
    position difference, metres, along the best-matching paths (0 when positions must be equal, ``tol`` = 0).
    Events and final statuses always match exactly."""
    states = {lts.start: 0.0}
    for (obs, final) in run:
        nxt: dict[Hashable, float] = {}
        for s, dev in states.items():
            for (o, f), t in lts.next(s):
                if f != final or (o is None) != (obs is None) or (o is not None and o[0] != obs[0]):
                    continue
                d = 0.0 if o is None else float(np.max(np.abs(np.subtract(o[1], obs[1])), initial=0.0))
                if d <= tol:
                    nxt[t] = min(nxt.get(t, np.inf), max(dev, d))
        if not nxt:
            return None
        states = nxt
    return min(states.values())


def random_run(spec: BehaviourSpec, rng: np.random.Generator, ticks: int) -> list[Label]:
    """One random execution of at most ``ticks`` ticks, as labels."""
    interp = Interpreter(spec)
    oracle = RandomOracle(rng)
    out: list[Label] = []
    for _ in range(ticks):
        try:
            obs, _ = interp.tick(oracle)
        except NeverEnds:
            out.append((None, "NEVER"))
            break
        out.append((obs, interp.done))
        if interp.done is not None:
            break
    return out


def first_error(spec: BehaviourSpec, k: int) -> BehaviourError | None:
    """The BehaviourError an execution of at most ``k`` ticks raises (breadth first over merged states), or
    None if none does."""
    lts = reference_lts(spec)
    level, seen = [lts.start], {lts.start}
    try:
        for _ in range(k):
            nxt = []
            for s in level:
                for (_, final), t in lts.next(s):
                    if final is None and t not in seen:
                        seen.add(t)
                        nxt.append(t)
            level = nxt
    except BehaviourError as e:
        return e
    return None
