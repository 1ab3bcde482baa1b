"""Parse NuSMV / nuXmv output: property results and counterexample traces.

The format (NuSMV 2.5.4, verified; nuXmv documented, it indents the same lines):

    -- invariant <expr>  is false
    -- as demonstrated by the following execution sequence
    Trace Description: AG alpha Counterexample
    Trace Type: Counterexample
    -> State: 1.1 <-
      v_x = 0
    -> Input: 1.2 <-
      i_d = 1
    -- Loop starts here
    -> State: 1.2 <-
      v_x = 1

The default trace plugin prints only the variables that changed since the
previous state (or previous input block); ``show_traces -v`` prints all of them.
Either way :func:`parse_output` returns full valuations, carried forward. Input
block ``k.(j+1)`` labels the step from state ``k.j`` to ``k.(j+1)``. Names not in
the caller's map (defines, helpers) are ignored by :func:`to_trace`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from voxcegar.core.model import BoolType, EnumType, IntType, Model
from voxcegar.core.result import BackendError, Trace

BLOCK_RE = re.compile(r"^\s*-> (State|Input): (\d+)\.(\d+) <-\s*$")
ASSIGN_RE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_$#\-\.\[\]]*) = (.*?)\s*$")
STATUS_RE = re.compile(r"^\s*-- (invariant|specification) (.*?)\s+is (true|false|unknown)\s*$")
NO_PROOF_RE = re.compile(r"^\s*-- no proof or counterexample found with bound (\d+)")
CANNOT_PROVE_RE = re.compile(r"^\s*-- cannot prove the (invariant|specification)")
LOOP_RE = re.compile(r"^\s*-- Loop starts here\s*$")
HEADER_RE = re.compile(r"^\s*(Trace Description:|Trace Type:|<!-- #+ Trace number)")
INT_RE = re.compile(r"^-?\d+$")
WORD_RE = re.compile(r"^0ud\d+_(\d+)$")   # an unsigned word (the emitter writes large ranges as words)


class TraceParseError(BackendError):
    """The checker's output does not have the expected shape."""


@dataclass
class RawTrace:
    """A trace as printed: full valuations (strings) per state and per input block."""

    number: int
    states: list[dict[str, str]] = field(default_factory=list)
    inputs: list[dict[str, str]] = field(default_factory=list)  # inputs[j]: block leading into state j
    loop_start: int | None = None                            # index of the state a loop returns to


@dataclass
class SmvResult:
    """One result line: ``status`` is ``true``, ``false`` or ``unknown``."""

    kind: str            # "invariant" or "specification"
    text: str            # the property as NuSMV echoed it (normalised: do not match on it)
    status: str
    trace: RawTrace | None = None
    bound: int | None = None


def parse_output(text: str) -> tuple[list[SmvResult], dict[int, RawTrace]]:
    """All results in order (each ``false`` one with the trace printed after it), and every trace by number."""
    results: list[SmvResult] = []
    traces: dict[int, RawTrace] = {}
    cur: RawTrace | None = None
    block: dict[str, str] | None = None   # the valuation being filled
    carry_state: dict[str, str] = {}
    carry_input: dict[str, str] = {}
    pending_loop = False
    owner: SmvResult | None = None        # the false result waiting for its trace

    def close() -> None:
        nonlocal cur, block
        cur, block = None, None

    for line in text.splitlines():
        m = BLOCK_RE.match(line)
        if m:
            kind, num, idx = m.group(1), int(m.group(2)), int(m.group(3))
            if cur is None or cur.number != num or (kind == "State" and idx == 1):
                cur = RawTrace(number=num)
                traces[num] = cur
                carry_state, carry_input = {}, {}
                if owner is not None and owner.trace is None:
                    owner.trace = cur
                owner = None
            if kind == "State":
                if idx != len(cur.states) + 1:
                    raise TraceParseError(f"trace {num}: state {num}.{idx} out of order")
                block = dict(carry_state)
                cur.states.append(block)
                if len(cur.inputs) < len(cur.states):
                    cur.inputs.append({})  # no Input block before this state
                if pending_loop:
                    cur.loop_start = len(cur.states) - 1
                    pending_loop = False
                carry_state = block
            else:
                if idx != len(cur.states) + 1:
                    raise TraceParseError(f"trace {num}: input {num}.{idx} out of order")
                block = dict(carry_input)
                cur.inputs.append(block)
                carry_input = block
            continue
        if LOOP_RE.match(line):
            pending_loop = True
            continue
        if cur is not None and block is not None:
            a = ASSIGN_RE.match(line)
            if a:
                block[a.group(1)] = a.group(2)
                continue
        s = STATUS_RE.match(line)
        if s:
            close()
            res = SmvResult(kind=s.group(1), text=s.group(2), status=s.group(3))
            results.append(res)
            owner = res if res.status == "false" else None
            continue
        n = NO_PROOF_RE.match(line)
        if n:
            close()
            results.append(SmvResult(kind="invariant", text="", status="unknown", bound=int(n.group(1))))
            owner = None
            continue
        if CANNOT_PROVE_RE.match(line):
            close()
            results.append(SmvResult(kind="invariant", text="", status="unknown"))
            owner = None
            continue
        if HEADER_RE.match(line) or not line.strip() or line.lstrip().startswith("-- as demonstrated"):
            continue
        close()  # anything else ends a trace
    return results, traces


def _value(raw: str, t: object, name: str) -> int:
    if isinstance(t, BoolType):
        if raw == "TRUE":
            return 1
        if raw == "FALSE":
            return 0
        if raw in ("0", "1"):
            return int(raw)
    elif isinstance(t, IntType):
        if INT_RE.match(raw):
            return int(raw)
        w = WORD_RE.match(raw)
        if w:
            return int(w.group(1))
    elif isinstance(t, EnumType):
        if INT_RE.match(raw):
            return int(raw)  # emitted as a 0..n-1 range
        w = WORD_RE.match(raw)
        if w:
            return int(w.group(1))
        for pos, v in enumerate(t.values):
            if raw in (v, "e_" + v):
                return pos
    raise TraceParseError(f"cannot read value {raw!r} of {name} ({t})")


def to_trace(raw: RawTrace, model: Model, state_names: dict[str, str], input_names: dict[str, str],
             invariant: str) -> Trace:
    """Map a raw trace onto the IR: one step per state, IR names, integer values.

    ``state_names`` / ``input_names`` map SMV names to IR names. An input is read
    from the state block when it was a VAR, else from the Input block that leaves
    the state (an IVAR); an input the last state has no value for (an IVAR after
    the last state) takes the least value of its domain.
    """
    if not raw.states:
        raise TraceParseError(f"trace {raw.number} has no states")
    steps: list[dict[str, int]] = []
    for j, st in enumerate(raw.states):
        step: dict[str, int] = {}
        for smv, ir in state_names.items():
            if smv not in st:
                raise TraceParseError(f"trace {raw.number}, state {j + 1}: no value for {smv}")
            step[ir] = _value(st[smv], model.state[ir], smv)
        following = raw.inputs[j + 1] if j + 1 < len(raw.inputs) else {}
        for smv, ir in input_names.items():
            t = model.inputs[ir]
            if smv in st:
                step[ir] = _value(st[smv], t, smv)
            elif smv in following:
                step[ir] = _value(following[smv], t, smv)
            else:
                step[ir] = t.lo if isinstance(t, IntType) else 0
        steps.append(step)
    return Trace(steps=steps, invariant=invariant)
