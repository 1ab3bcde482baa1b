"""Result types shared by backends and the loop, and the replay of a trace.

A backend returns a :class:`CheckResult`. When the verdict is UNSAFE it carries a
:class:`Trace`: for each step, the value of every state variable and input (ints;
booleans as 0/1, enums as their position), ending at the first step where the
named invariant is false. :func:`replay` checks any trace against the model with
the reference evaluator, so no backend's counterexample is trusted unchecked.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any
from collections.abc import Callable

import numpy as np

from . import errors
from .model import Model, evaluate


class Verdict(str, enum.Enum):  # noqa: UP042  (StrEnum would change str()/format() of verdicts that callers print)
    SAFE = "safe"
    UNSAFE = "unsafe"
    UNKNOWN = "unknown"


class Proof(str, enum.Enum):  # noqa: UP042  (as Verdict)
    """How a SAFE verdict was established."""

    COMPLETE = "complete"          # exhaustive explicit search of the reachable states
    BDD_FIXPOINT = "bdd-fixpoint"  # symbolic reachability reached a fixpoint
    K_INDUCTION = "k-induction"
    IC3 = "ic3"
    THRESHOLD = "completeness-threshold"  # a bound proved to cover every reachable state


@dataclass
class Trace:
    """A backend's counterexample in the model's own terms."""

    steps: list[dict[str, int]]   # state and input values per step
    invariant: str                # the invariant violated at the last step

    @property
    def length(self) -> int:
        return len(self.steps)


@dataclass
class CheckResult:
    verdict: Verdict
    backend: str
    proof: Proof | None = None       # set iff SAFE
    reason: str | None = None        # set iff UNKNOWN
    trace: Trace | None = None       # set iff UNSAFE
    seconds: float = 0.0
    stats: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.verdict is Verdict.SAFE and self.proof is None:
            raise ValueError("a SAFE result needs a proof kind")
        if self.verdict is Verdict.UNSAFE and self.trace is None:
            raise ValueError("an UNSAFE result needs a trace")
        if self.verdict is Verdict.UNKNOWN and not self.reason:
            raise ValueError("an UNKNOWN result needs a reason")


ProgressFn = Callable[[dict[str, Any]], None]


BackendError = errors.BackendError  # the checker failed (crash, bad exit, unparsable output); never a verdict


class TraceError(BackendError):
    """A backend's trace does not replay on the model."""


def _in_domain(model: Model, name: str, value: int) -> bool:
    lo, hi = model.type_of(name).span()
    return lo <= value <= hi


def replay(model: Model, trace: Trace) -> Trace:
    """Check that ``trace`` is a genuine counterexample of ``model``; raise :class:`TraceError` if not.

    Checks: every value in its domain, step 0 satisfies init, each step follows from
    the previous by next, and the named invariant fails at the last step. Inputs are
    free, so they need only be in their domain. Returns the trace cut at the first
    step where the invariant fails (a non-shortest engine may pass an earlier one).
    """
    if trace.invariant not in model.invariants:
        raise TraceError(f"trace names unknown invariant {trace.invariant!r}")
    if not trace.steps:
        raise TraceError("empty trace")
    inv = model.invariants[trace.invariant]
    names = list(model.state) + list(model.inputs)
    for t, step in enumerate(trace.steps):
        missing = [n for n in names if n not in step]
        if missing:
            raise TraceError(f"step {t}: no value for {', '.join(missing)}")
        for n in names:
            if not _in_domain(model, n, int(step[n])):
                raise TraceError(f"step {t}: {n} = {step[n]} is outside its domain")
    # evaluate every step at once: columns of values over the steps
    cols = {n: np.array([int(s[n]) for s in trace.steps], dtype=np.int64) for n in names}
    first = {n: c[0] for n, c in cols.items()}
    for v, opts in model.init.items():
        if not any(int(evaluate(o, first, model)) == first[v] for o in opts):
            raise TraceError(f"step 0: {v} = {first[v]} is not an initial value")
    if len(trace.steps) > 1:
        prev = {n: c[:-1] for n, c in cols.items()}
        cache: dict[str, Any] = {}
        for v, opts in model.next.items():
            ok = np.zeros(len(trace.steps) - 1, dtype=bool)
            for o in opts:
                ok |= np.broadcast_to(evaluate(o, prev, model, cache), ok.shape) == cols[v][1:]
            if not ok.all():
                t = int(np.argmin(ok)) + 1
                raise TraceError(f"step {t}: {v} = {cols[v][t]} does not follow from step {t - 1}")
    holds = np.broadcast_to(evaluate(inv, cols, model), (len(trace.steps),))
    if holds.all():
        raise TraceError(f"invariant {trace.invariant} holds at every step of the trace")
    t = int(np.argmin(holds))
    return Trace(steps=[dict(s) for s in trace.steps[: t + 1]], invariant=trace.invariant)
