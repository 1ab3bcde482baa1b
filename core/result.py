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


class Trace:
    """A backend's counterexample in the model's own terms: per step the value of every state variable and
    input, given as ``steps`` (one dict per step) or as ``columns`` (name -> (k,) int array, what a long run
    keeps cheaply); each form is made from the other when first asked for."""

    def __init__(self, steps: list[dict[str, int]] | None = None, invariant: str = "", *,
                 columns: dict[str, np.ndarray] | None = None) -> None:
        if (steps is None) == (columns is None):
            raise ValueError("a trace is given by its steps or by its columns")
        self._steps = steps
        self._columns = columns
        self.invariant = invariant  # the invariant violated at the last step

    @property
    def steps(self) -> list[dict[str, int]]:
        if self._steps is None:
            assert self._columns is not None
            names = list(self._columns)
            rows = np.stack([self._columns[n] for n in names], axis=1).tolist() if names else []
            self._steps = [dict(zip(names, r, strict=True)) for r in rows]
        return self._steps

    def columns(self, names: list[str]) -> dict[str, np.ndarray]:
        """name -> (k,) int64 values over the steps; KeyError naming a step without a value for a name."""
        if self._columns is None or any(n not in self._columns for n in names):
            cols = {}
            for n in names:
                try:
                    cols[n] = np.array([int(s[n]) for s in self.steps], dtype=np.int64)
                except KeyError:
                    t = next(i for i, s in enumerate(self.steps) if n not in s)
                    raise KeyError(t) from None
            self._columns = {**(self._columns or {}), **cols}
        return {n: self._columns[n] for n in names}

    def last(self) -> dict[str, int]:
        """The values at the last step."""
        if self._steps is not None:
            return self._steps[-1]
        assert self._columns is not None
        return {n: int(c[-1]) for n, c in self._columns.items()}

    @property
    def length(self) -> int:
        if self._steps is not None:
            return len(self._steps)
        assert self._columns is not None
        return len(next(iter(self._columns.values()))) if self._columns else 0

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Trace) and (self.invariant, self.steps) == (other.invariant, other.steps)

    def __repr__(self) -> str:
        return f"Trace({self.length} steps, invariant={self.invariant!r})"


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


def replay(model: Model, trace: Trace) -> Trace:
    """Check that ``trace`` is a genuine counterexample of ``model``; raise :class:`TraceError` if not.

    Checks: every value in its domain, step 0 satisfies init, each step follows from
    the previous by next, and the named invariant fails at the last step. Inputs are
    free, so they need only be in their domain. Returns the trace cut at the first
    step where the invariant fails (a non-shortest engine may pass an earlier one).
    """
    if trace.invariant not in model.invariants:
        raise TraceError(f"trace names unknown invariant {trace.invariant!r}")
    if not trace.length:
        raise TraceError("empty trace")
    inv = model.invariants[trace.invariant]
    names = list(model.state) + list(model.inputs)
    # every step at once: columns of values over the steps
    try:
        cols = trace.columns(names)
    except KeyError as exc:
        t = int(exc.args[0])
        missing = [n for n in names if n not in trace.steps[t]]
        raise TraceError(f"step {t}: no value for {', '.join(missing)}") from None
    for n in names:
        lo, hi = model.type_of(n).span()
        out = (cols[n] < lo) | (cols[n] > hi)
        if out.any():
            t = int(np.argmax(out))
            raise TraceError(f"step {t}: {n} = {int(cols[n][t])} is outside its domain")
    first = {n: c[0] for n, c in cols.items()}
    for v, opts in model.init.items():
        if not any(int(evaluate(o, first, model)) == first[v] for o in opts):
            raise TraceError(f"step 0: {v} = {first[v]} is not an initial value")
    k = trace.length
    if k > 1:
        prev = {n: c[:-1] for n, c in cols.items()}
        cache: dict[str, Any] = {}
        for v, opts in model.next.items():
            ok = np.zeros(k - 1, dtype=bool)
            for o in opts:
                ok |= np.broadcast_to(evaluate(o, prev, model, cache), ok.shape) == cols[v][1:]
            if not ok.all():
                t = int(np.argmin(ok)) + 1
                raise TraceError(f"step {t}: {v} = {cols[v][t]} does not follow from step {t - 1}")
    holds = np.broadcast_to(evaluate(inv, cols, model), (k,))
    if holds.all():
        raise TraceError(f"invariant {trace.invariant} holds at every step of the trace")
    t = int(np.argmin(holds))
    return Trace(columns={n: c[: t + 1].copy() for n, c in cols.items()}, invariant=trace.invariant)
