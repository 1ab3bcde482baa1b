"""Mutants of the reference interpreter: each a plausible misreading of BehaviorTree.CPP's source.

The cross-check is only as strong as its trees: a test (test_behaviour_reference.py, slow) swaps each mutant in
for the real node class and requires the hand-worked trees or the random trees to tell it apart. A mutant no
tree can tell apart is an equivalent reading, not a gap: RunOnce forgetting its result on halt is one (its
halt() only runs while the child is RUNNING, before there is a result), so it is not listed.
"""

from __future__ import annotations

import bt_reference as R
from bt_reference import FAILURE, IDLE, RUNNING, SKIPPED, SUCCESS


class SwmNoWakeUp(R.SequenceWithMemory):
    """Goes on with the next child in the same tick (no wake-up signal)."""

    def tick(self) -> str:
        n = len(self.children)
        if self.status == IDLE:
            self.skipped = 0
        self.status = RUNNING
        while self.current < n:
            s = self.children[self.current].execute_tick()
            if s == RUNNING:
                return RUNNING
            if s == FAILURE:
                for i in range(self.current, n):
                    self.halt_child(i)
                return FAILURE
            self.current += 1
            self.skipped += s == SKIPPED
        all_skipped = self.skipped == n
        self.reset_children()
        self.current, self.skipped = 0, 0
        return SKIPPED if all_skipped else SUCCESS


class RepeatNoWakeUp(R.Repeat):
    """Loops over instant cycles in one tick (no wake-up signal)."""

    def tick(self) -> str:
        cycles = self.int_port("num_cycles")
        self.status = RUNNING
        while self.repeat_count < cycles or cycles == -1:
            self.ctx.loop(self.bt)
            s = self.child.execute_tick()
            if s == SUCCESS:
                self.repeat_count += 1
                self.reset_child()
            elif s == FAILURE:
                self.repeat_count = 0
                self.reset_child()
                return FAILURE
            elif s == RUNNING:
                return RUNNING
            else:
                self.reset_child()
                return SKIPPED
        self.repeat_count = 0
        return SUCCESS


class ReactiveSequenceNoHalt(R.ReactiveSequence):
    """Leaves the other children running."""

    def halt_child(self, i: int) -> None:
        pass


class MotionResumes(R.Motion):
    """A halted motion keeps its path and, restarted, goes on along it."""

    def on_halted(self) -> None:
        pass

    def on_start(self) -> str:
        if self.path and self.done < len(self.path):
            return self.move()
        return super().on_start()


class IfThenElseReevaluates(R.IfThenElse):
    """Ticks the condition again every tick."""

    def tick(self) -> str:
        self.child_idx = 0
        return super().tick()


class PreconditionAlways(R.Precondition):
    """Evaluates ``if`` at every tick, also while the child runs."""

    def tick(self) -> str:
        self.children_running = False
        return super().tick()


class PreconditionForgetsOnHalt(R.Precondition):
    """Forgets that the child was started when halted."""

    def halt(self) -> None:
        self.children_running = False
        super().halt()


class ParallelChecksAtEnd(R.Parallel):
    """Checks the thresholds once after all children, not after each."""

    def tick(self) -> str:
        success_t = self.int_port("success_count", "-1")
        failure_t = self.int_port("failure_count", "1")
        n = len(self.children)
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
        if n - self.failure_count < required or self.failure_count >= self.threshold(failure_t):
            self.clear()
            self.reset_children()
            return FAILURE
        return SKIPPED if skipped == n else RUNNING


class TimeoutNeverFires(R.Timeout):
    """Treats time as if it never passed."""

    def tick(self) -> str:
        self.armed = False
        return super().tick()


class SwitchNoHalt(R.Switch):
    """Leaves the previous branch running when the variable changes."""

    def halt_child(self, i: int) -> None:
        pass


class KeepRunningPassesSkipped(R.KeepRunningUntilFailure):
    """Returns SKIPPED for a skipped child (the C++ returns its own status, RUNNING)."""

    def tick(self) -> str:
        self.status = RUNNING
        s = self.child.execute_tick()
        if s == SKIPPED:
            return SKIPPED
        if s == FAILURE:
            self.reset_child()
            return FAILURE
        if s == SUCCESS:
            self.reset_child()
        return RUNNING


class SequenceResumesAfterFailure(R.Sequence):
    """Keeps its index after a failure, like SequenceWithMemory."""

    def tick(self) -> str:
        n = len(self.children)
        if self.status == IDLE:
            self.skipped = 0
        self.status = RUNNING
        while self.current < n:
            s = self.children[self.current].execute_tick()
            if s == RUNNING:
                return RUNNING
            if s == FAILURE:
                self.reset_children()
                return FAILURE
            self.current += 1
            self.skipped += s == SKIPPED
        all_skipped = self.skipped == n
        self.reset_children()
        self.current, self.skipped = 0, 0
        return SKIPPED if all_skipped else SUCCESS


#: name -> the node classes it replaces (node type, or "<motion>" / "<outcome>")
MUTANTS: dict[str, dict[str, type[R.Node]]] = {
    "SequenceWithMemory without wake-up": {"SequenceWithMemory": SwmNoWakeUp},
    "SequenceWithMemory resets its index on halt": {"SequenceWithMemory": R.SequenceWithMemoryResetOnHalt},
    "Repeat without wake-up": {"Repeat": RepeatNoWakeUp},
    "ReactiveSequence halts nothing": {"ReactiveSequence": ReactiveSequenceNoHalt},
    "a halted motion resumes its old path": {"<motion>": MotionResumes},
    "IfThenElse re-evaluates its condition": {"IfThenElse": IfThenElseReevaluates},
    "Precondition evaluated every tick": {"Precondition": PreconditionAlways},
    "Precondition forgets on halt": {"Precondition": PreconditionForgetsOnHalt},
    "Parallel checks its thresholds after all children": {"Parallel": ParallelChecksAtEnd},
    "Timeout never fires": {"Timeout": TimeoutNeverFires},
    "Switch does not halt the old branch": {f"Switch{i}": SwitchNoHalt for i in range(2, 7)},
    "KeepRunningUntilFailure passes SKIPPED": {"KeepRunningUntilFailure": KeepRunningPassesSkipped},
    "Sequence resumes after a failure": {"Sequence": SequenceResumesAfterFailure},
}
