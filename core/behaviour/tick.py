"""The tick of a behaviour tree over an explicit state, every nondeterministic outcome enumerated.

:class:`Ticker` is BehaviorTree.CPP v4's ``TreeNode::executeTick`` and each node's ``tick()`` / ``halt()``
(``src/controls/*.cpp``, ``src/decorators/*.cpp``, ``src/actions/*.cpp``), over a :class:`TickState` (every
node's status and memory, the blackboard, the robot's position id) instead of objects: ``execute`` yields every
(status, state) a tick can end in, one per choice (an ``"any"`` outcome, a protective stop, a timer's expiry).
docs/behaviour.md states every rule; :mod:`.compile` explores the states.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..motion import MAX_POSES, sample_polyline
from .script import Env, Script, Value, parse_script
from .tree import BehaviourError, BtNode

if TYPE_CHECKING:
    from .spec import BehaviourSpec

IDLE, RUNNING, SUCCESS, FAILURE, SKIPPED = "IDLE", "RUNNING", "SUCCESS", "FAILURE", "SKIPPED"
DONE = (SUCCESS, FAILURE)
#: positions closer than this (metres, or joint units for an arm) are one position
SAME = 1e-9

CONTROLS = {"Sequence", "SequenceWithMemory", "ReactiveSequence", "Fallback", "ReactiveFallback", "IfThenElse",
            "WhileDoElse", "Parallel", "ParallelAll"} | {f"Switch{n}" for n in range(2, 7)}
DECORATORS = {"Inverter", "ForceSuccess", "ForceFailure", "Repeat", "RetryUntilSuccessful",
              "KeepRunningUntilFailure", "RunOnce", "Delay", "Timeout", "Precondition", "SubTree"}
LEAVES = {"AlwaysSuccess", "AlwaysFailure", "SetBlackboard", "Script", "ScriptCondition", "Sleep"}
PRE = ("_failureIf", "_successIf", "_skipIf", "_while")   # BehaviorTree.CPP's PreCond order
POST = ("_onHalted", "_onFailure", "_onSuccess", "_post")


@dataclass
class TickState:
    """One tick in progress: per node status and memory, the blackboard, the robot's position id, the events."""

    st: list[str]
    mem: list[Any]
    bb: Env                  # a dict of values, or the compiler's Board (entries as model variables)
    pos: int
    events: list[dict] = field(default_factory=list)
    mover: int = -1          # the motion node that moved the robot in this tick
    segment: int = -1        # the (node, target) segment it moved on

    def copy(self) -> TickState:
        return TickState(list(self.st), list(self.mem), self.bb.copy(), self.pos, list(self.events), self.mover,
                    self.segment)


def _split(c: TickState, k: int) -> list[TickState]:
    """``k`` independent contexts for ``k`` choices (the original is not used after)."""
    return [c] if k == 1 else [c.copy() for _ in range(k)]


class Ticker:
    """Static checks of the tree, then the tick semantics over :class:`TickState`."""

    def __init__(self, spec: BehaviourSpec) -> None:
        self.spec = spec
        self.nodes: list[BtNode] = list(spec.tree.walk())
        self.index = {id(n): i for i, n in enumerate(self.nodes)}
        self.kids = [[self.index[id(c)] for c in n.children] for n in self.nodes]
        self.parent = [-1] * len(self.nodes)
        for i, ks in enumerate(self.kids):
            for k in ks:
                self.parent[k] = i
        self.scripts: list[dict[str, Script]] = [{} for _ in self.nodes]
        self.targets = {name: np.asarray(t, dtype=float) for name, t in spec.targets.items()}
        if spec.start not in self.targets:
            root = spec.tree
            raise BehaviourError(root.file, root.line, f"behaviour start {spec.start!r} names no target")
        self.cfg: list[np.ndarray] = []         # position id -> configuration (D,)
        self._pos_key: dict[tuple, int] = {}
        self._paths: dict[tuple[int, str], tuple[int, ...]] = {}
        self.target_pos = {name: self.pos_id(t) for name, t in self.targets.items()}
        self.segments: list[str] = ["start"]
        self._segment_id: dict[tuple[int, str], int] = {}
        for i in range(len(self.nodes)):
            self._check(i)

    # ---- static checks -------------------------------------------------------------------------------------
    def fail(self, i: int, message: str) -> BehaviourError:
        n = self.nodes[i]
        return BehaviourError(n.file, n.line, f"{n.kind} {n.path or n.name!r}: {message}")

    def _script(self, i: int, key: str, code: str) -> None:
        n = self.nodes[i]
        self.scripts[i][key] = parse_script(code, n.file, n.line)

    def _int_attr(self, i: int, key: str, default: int | None) -> int:
        raw = self.nodes[i].attrs.get(key)
        if raw is None:
            if default is None:
                raise self.fail(i, f"missing port {key!r}")
            return default
        try:
            return int(raw.strip())
        except ValueError:
            raise self.fail(i, f"{key}={raw!r}: not an integer literal") from None

    def _check(self, i: int) -> None:
        n, kind, k = self.nodes[i], self.nodes[i].kind, len(self.kids[i])
        for key in PRE + POST:
            if key in n.attrs:
                self._script(i, key, n.attrs[key])
        if kind in self.spec.motions:
            port = self.spec.motions[kind].port
            if port not in n.attrs:
                raise self.fail(i, f"missing port {port!r}")
            t = n.attrs[port]
            if not _is_ref(t) and t not in self.targets:
                raise self.fail(i, f"{port}={t!r} names no target (targets: {', '.join(sorted(self.targets))})")
            want = 0
        elif kind in self.spec.outcomes or kind in LEAVES:
            want = 0
            if kind in ("Script", "ScriptCondition"):
                if "code" not in n.attrs:
                    raise self.fail(i, "missing port 'code'")
                self._script(i, "code", n.attrs["code"])
            elif kind == "SetBlackboard":
                for port in ("output_key", "value"):
                    if port not in n.attrs:
                        raise self.fail(i, f"missing port {port!r}")
            elif kind == "Sleep":
                self._int_attr(i, "msec", None)
        elif kind in DECORATORS:
            want = 1
            if kind == "Repeat":
                self._int_attr(i, "num_cycles", None)
            elif kind == "RetryUntilSuccessful":
                self._int_attr(i, "num_attempts", None)
            elif kind == "Delay":
                self._int_attr(i, "delay_msec", None)
            elif kind == "Timeout":
                self._int_attr(i, "msec", None)
            elif kind == "RunOnce":
                v = n.attrs.get("then_skip", "true").strip().lower()
                if v not in ("true", "false", "1", "0"):
                    raise self.fail(i, f"then_skip={n.attrs['then_skip']!r}: not true or false")
            elif kind == "Precondition":
                if "if" not in n.attrs:
                    raise self.fail(i, "missing port 'if'")
                self._script(i, "if", n.attrs["if"])
                e = n.attrs.get("else", FAILURE)
                if e not in (SUCCESS, FAILURE, RUNNING, SKIPPED):
                    raise self.fail(i, f"else={e!r}: not SUCCESS, FAILURE, RUNNING or SKIPPED")
            elif kind == "SubTree" and "_init" in n.attrs:
                self._script(i, "_init", n.attrs["_init"])
        elif kind in CONTROLS:
            if kind in ("IfThenElse", "WhileDoElse"):
                if k not in (2, 3):
                    raise self.fail(i, f"needs 2 or 3 children, has {k}")
            elif kind.startswith("Switch"):
                cases = int(kind[6:])
                if k != cases + 1:
                    raise self.fail(i, f"needs {cases + 1} children ({cases} cases and the default), has {k}")
                if "variable" not in n.attrs:
                    raise self.fail(i, "missing port 'variable'")
            elif kind == "Parallel":
                s, f = self._int_attr(i, "success_count", -1), self._int_attr(i, "failure_count", 1)
                if _threshold(s, k) > k or _threshold(f, k) > k:
                    raise self.fail(i, f"success_count={s}, failure_count={f}: more than its {k} children")
            elif kind == "ParallelAll":
                f = self._int_attr(i, "max_failures", 1)
                if _threshold(f, k) > k:
                    raise self.fail(i, f"max_failures={f}: more than its {k} children")
            if k == 0:
                raise self.fail(i, "a control node needs children")
            return
        else:
            raise self.fail(i, "unknown node type (not built in, not in [behaviour.motions] or "
                               "[behaviour.outcomes])")
        if k != want:
            raise self.fail(i, f"needs {want} child{'ren' if want != 1 else ''}, has {k}")

    # ---- positions and paths -------------------------------------------------------------------------------
    def pos_id(self, q: np.ndarray) -> int:
        """The id of configuration ``q`` (D,), equal ones (within :data:`SAME`) sharing one id."""
        key = tuple(np.round(np.asarray(q, dtype=float) / SAME).astype(np.int64).tolist())
        got = self._pos_key.get(key)
        if got is None:
            got = self._pos_key[key] = len(self.cfg)
            self.cfg.append(np.asarray(q, dtype=float))
        return got

    def path(self, start: int, target: str) -> tuple[int, ...]:
        """Position ids of the motion from ``start`` to ``target``, the start excluded, the target included;
        empty when the robot is there already."""
        key = (start, target)
        got = self._paths.get(key)
        if got is None:
            a, b = self.cfg[start], self.targets[target]
            if float(np.linalg.norm(b - a)) <= SAME:
                got = ()
            else:
                w = np.stack([a, b])
                poses = self.spec.sample(w) if self.spec.sample is not None else sample_polyline(w, self.spec.step)
                got = tuple(self.pos_id(p) for p in poses[1:-1]) + (self.target_pos[target],)
            if len(self.cfg) > MAX_POSES:
                raise BehaviourError(self.spec.tree.file, self.spec.tree.line,
                                     f"over {MAX_POSES} distinct poses; increase the step")
            self._paths[key] = got
        return got

    def segment(self, i: int, target: str) -> int:
        key = (i, target)
        got = self._segment_id.get(key)
        if got is None:
            port = self.spec.motions[self.nodes[i].kind].port
            got = self._segment_id[key] = len(self.segments)
            self.segments.append(f"{self.nodes[i].path}({port}={target})")
        return got

    # ---- scripts -------------------------------------------------------------------------------------------
    def run(self, i: int, key: str, c: TickState) -> Value | None:
        value, c.bb = self.scripts[i][key].run(c.bb)
        return value

    def cond(self, i: int, key: str, c: TickState) -> bool:
        v = self.run(i, key, c)
        if not isinstance(v, bool):
            s = self.scripts[i][key]
            raise BehaviourError(s.file, s.line, f"{key}={s.code!r}: gives {v!r}, not true or false")
        return v

    def read(self, i: int, port: str, c: TickState) -> Value:
        """A port's value: ``{x}`` reads blackboard entry x (an error when unset), else the literal."""
        raw = self.nodes[i].attrs[port]
        if not _is_ref(raw):
            return raw
        name = raw.strip()[1:-1]
        if name not in c.bb:
            raise self.fail(i, f"{port}={raw!r}: blackboard entry {name!r} is read before it is set")
        return c.bb[name]

    def initial_bb(self) -> dict[str, Value]:
        """The blackboard before the first tick: every SubTree's literal ports (its ``_init``), in tree order.
        ``XMLParser::PImpl::recursivelyCreateSubtree`` writes them once, when the tree is created; a subtree that
        overwrites such an entry sees its own value when it runs again."""
        bb: dict[str, Value] = {}
        for i in range(len(self.nodes)):
            if "_init" in self.scripts[i]:
                bb = cast(dict, self.scripts[i]["_init"].run(bb)[1])
        return bb

    # ---- ticking -------------------------------------------------------------------------------------------
    def execute(self, i: int, c: TickState) -> Iterator[tuple[str, TickState]]:
        """``TreeNode::executeTick``: pre-conditions, the node's own tick, post-conditions, the status kept."""
        n = self.nodes[i]
        pre = self.pre(i, c) if any(k in self.scripts[i] for k in PRE) else None
        outs = iter([(pre, c)]) if pre is not None else self.tick(i, c)
        for status, c2 in outs:
            if status in DONE:
                if status == SUCCESS and "_onSuccess" in self.scripts[i]:
                    self.run(i, "_onSuccess", c2)
                if status == FAILURE and "_onFailure" in self.scripts[i]:
                    self.run(i, "_onFailure", c2)
                if "_post" in self.scripts[i]:
                    self.run(i, "_post", c2)
            if status != SKIPPED:   # a skipped node stays IDLE, its parent sees SKIPPED
                c2.st[i] = status
            if n.kind in DECORATORS:  # DecoratorNode::executeTick: a finished child is reset
                ch = self.kids[i][0]
                if c2.st[ch] in DONE:
                    c2.st[ch] = IDLE
            if not self.kids[i]:
                c2.events.append({"node": n.path, "status": status})
            yield status, c2

    def pre(self, i: int, c: TickState) -> str | None:
        """``checkPreConditions``: _failureIf, _successIf, _skipIf when IDLE; _while when IDLE or RUNNING."""
        s = self.scripts[i]
        if c.st[i] == IDLE:
            for key, result in zip(PRE[:3], (FAILURE, SUCCESS, SKIPPED), strict=True):
                if key in s and self.cond(i, key, c):
                    return result
            if "_while" in s and not self.cond(i, "_while", c):
                return SKIPPED
        elif c.st[i] == RUNNING and "_while" in s and not self.cond(i, "_while", c):
            self.halt_node(i, c)
            return SKIPPED
        return None

    def halt_node(self, i: int, c: TickState) -> None:
        """``haltNode``: the node's halt (its memory and its children reset), then _onHalted."""
        kind = self.nodes[i].kind
        if kind in CONTROLS or kind in DECORATORS:
            self.reset_children(i, c)
            # BT.CPP's halt() of these resets nothing of their own: SequenceWithMemory keeps its index
            # (ControlNode::halt only, since f3a6c429), RunOnce and Precondition have no halt()
            if kind not in ("SequenceWithMemory", "RunOnce", "Precondition"):
                c.mem[i] = None
        else:
            c.mem[i] = None   # a motion's path is forgotten, the robot stays; a Sleep's timer cancelled
        c.st[i] = IDLE
        if "_onHalted" in self.scripts[i]:
            self.run(i, "_onHalted", c)

    def halt_child(self, ch: int, c: TickState) -> None:
        """``haltChild``: halt a RUNNING child, then reset its status."""
        if c.st[ch] == RUNNING:
            self.halt_node(ch, c)
        c.st[ch] = IDLE

    def reset_children(self, i: int, c: TickState) -> None:
        for ch in self.kids[i]:
            self.halt_child(ch, c)

    def tick(self, i: int, c: TickState) -> Iterator[tuple[str, TickState]]:
        kind = self.nodes[i].kind
        if kind in self.spec.motions:
            return self.t_motion(i, c)
        if kind in self.spec.outcomes and kind not in LEAVES:
            want = self.spec.outcomes[kind]
            statuses = [SUCCESS, FAILURE] if want == "any" else [SUCCESS if want == "success" else FAILURE]
            return iter(list(zip(statuses, _split(c, len(statuses)), strict=True)))
        method = getattr(self, "t_" + (kind if not kind.startswith("Switch") else "Switch"))
        return cast(Iterator[tuple[str, TickState]], method(i, c))

    # leaves
    def t_AlwaysSuccess(self, _i: int, c: TickState):
        yield SUCCESS, c

    def t_AlwaysFailure(self, _i: int, c: TickState):
        yield FAILURE, c

    def t_Script(self, i: int, c: TickState):
        self.run(i, "code", c)
        yield SUCCESS, c

    def t_ScriptCondition(self, i: int, c: TickState):
        yield (SUCCESS if self.cond(i, "code", c) else FAILURE), c

    def t_SetBlackboard(self, i: int, c: TickState):
        # output_key is a port like any other: "{x}" names the entry whose value is the key (getInput)
        key = self.read(i, "output_key", c)
        if not isinstance(key, str):
            raise self.fail(i, f"output_key = {key!r}: not a blackboard name")
        key = key.strip()
        raw = self.nodes[i].attrs["value"]
        if _is_ref(raw):
            c.bb[key] = self.read(i, "value", c)
        else:   # a literal: typed for a new entry, converted to the type of an existing one (as BT.CPP does)
            old = c.bb.get(key)
            text = raw.strip()
            if old is None:
                c.bb[key] = _literal(raw)
            elif isinstance(old, bool):
                if text.lower() not in ("true", "false"):
                    raise self.fail(i, f"value={raw!r} into the bool entry {key!r}")
                c.bb[key] = text.lower() == "true"
            elif isinstance(old, int):
                if not _is_int(text):
                    raise self.fail(i, f"value={raw!r} into the int entry {key!r}")
                c.bb[key] = int(text)
            else:
                c.bb[key] = raw
        yield SUCCESS, c

    def t_Sleep(self, i: int, c: TickState):
        if c.st[i] in DONE:   # StatefulActionNode::tick re-ticked before a reset: its last status again
            yield c.st[i], c
        elif c.st[i] == IDLE:   # onStart: RUNNING unless msec <= 0; the timer never expires in its first tick
            yield (SUCCESS if self._int_attr(i, "msec", None) <= 0 else RUNNING), c
        else:                 # onRunning: still waiting, or expired
            a, b = _split(c, 2)
            yield RUNNING, a
            yield SUCCESS, b

    def t_motion(self, i: int, c: TickState):
        anywhere = self.spec.motion_failure == "anywhere"
        if c.st[i] in DONE:   # re-ticked before a reset (StatefulActionNode): its last status, no motion
            yield c.st[i], c
            return
        if c.st[i] == IDLE:   # onStart: the path from here
            port = self.spec.motions[self.nodes[i].kind].port
            target = self.read(i, port, c)
            if not isinstance(target, str) or target not in self.targets:
                raise self.fail(i, f"{port} = {target!r} names no target")
            path = self.path(c.pos, target)
            if not path:
                yield SUCCESS, c
                return
            k = 0
        else:
            start, target, k = c.mem[i]
            path = self.path(start, target)
            if k == len(path) - 1:   # at the target
                c.mem[i] = None
                yield SUCCESS, c
                return
            k += 1
        cs = _split(c, 2 if anywhere else 1)
        if anywhere:
            cs[1].mem[i] = None
            yield FAILURE, cs[1]
        c = cs[0]
        if c.mover >= 0:
            raise self.fail(i, f"moves the robot in the same tick as {self.nodes[c.mover].path!r} "
                               f"(two motions at once under a Parallel)")
        if c.st[i] == IDLE:
            c.mem[i] = (c.pos, target, 0)
        else:
            c.mem[i] = (c.mem[i][0], target, k)
        c.pos, c.mover, c.segment = path[k], i, self.segment(i, str(target))
        yield RUNNING, c

    # controls
    def t_Sequence(self, i: int, c: TickState):
        if c.st[i] not in (RUNNING, SUCCESS, FAILURE):
            c.mem[i] = _pair((c.mem[i] or (0, 0))[0], 0)   # skipped_count_ = 0
        c.st[i] = RUNNING
        yield from self._seq(i, c, memory=False)

    def t_SequenceWithMemory(self, i: int, c: TickState):
        if c.st[i] not in (RUNNING, SUCCESS, FAILURE):
            c.mem[i] = _pair((c.mem[i] or (0, 0))[0], 0)
        c.st[i] = RUNNING
        yield from self._seq(i, c, memory=True)

    def _seq(self, i: int, c: TickState, memory: bool):
        idx, skipped = c.mem[i] or (0, 0)
        ks = self.kids[i]
        if idx == len(ks):
            self.reset_children(i, c)
            c.mem[i] = None
            yield (SKIPPED if skipped == len(ks) else SUCCESS), c
            return
        ch = ks[idx]
        prev = c.st[ch]
        for s, c2 in self.execute(ch, c):
            if s == RUNNING:
                c2.mem[i] = _pair(idx, skipped)
                yield RUNNING, c2
            elif s == FAILURE:
                if memory:   # the failed child and those after it are halted, the index kept
                    for j in ks[idx:]:
                        self.halt_child(j, c2)
                    c2.mem[i] = _pair(idx, skipped)
                else:
                    self.reset_children(i, c2)
                    c2.mem[i] = None
                yield FAILURE, c2
            elif s == SUCCESS:
                c2.mem[i] = (idx + 1, skipped)
                if memory and prev == IDLE and idx + 1 < len(ks):
                    yield RUNNING, c2   # the wake-up signal: the tick ends here, the next one resumes
                else:
                    yield from self._seq(i, c2, memory)
            else:   # SKIPPED
                c2.mem[i] = (idx + 1, skipped + 1)
                yield from self._seq(i, c2, memory)

    def t_Fallback(self, i: int, c: TickState):
        if c.st[i] not in (RUNNING, SUCCESS, FAILURE):
            c.mem[i] = _pair((c.mem[i] or (0, 0))[0], 0)
        c.st[i] = RUNNING
        yield from self._fallback(i, c)

    def _fallback(self, i: int, c: TickState):
        idx, skipped = c.mem[i] or (0, 0)
        ks = self.kids[i]
        if idx == len(ks):
            self.reset_children(i, c)
            c.mem[i] = None
            yield (SKIPPED if skipped == len(ks) else FAILURE), c
            return
        for s, c2 in self.execute(ks[idx], c):
            if s == RUNNING:
                c2.mem[i] = _pair(idx, skipped)
                yield RUNNING, c2
            elif s == SUCCESS:
                self.reset_children(i, c2)
                c2.mem[i] = None
                yield SUCCESS, c2
            else:
                c2.mem[i] = (idx + 1, skipped + (s == SKIPPED))
                yield from self._fallback(i, c2)

    def t_ReactiveSequence(self, i: int, c: TickState):
        c.st[i] = RUNNING
        yield from self._reactive(i, c, 0, True, stop=FAILURE)

    def t_ReactiveFallback(self, i: int, c: TickState):
        c.st[i] = RUNNING
        yield from self._reactive(i, c, 0, True, stop=SUCCESS)

    def _reactive(self, i: int, c: TickState, idx: int, all_skipped: bool, stop: str):
        ks = self.kids[i]
        if idx == len(ks):
            self.reset_children(i, c)
            yield (SKIPPED if all_skipped else (SUCCESS if stop == FAILURE else FAILURE)), c
            return
        for s, c2 in self.execute(ks[idx], c):
            if s == RUNNING:
                for j in ks:
                    if j != ks[idx]:
                        self.halt_child(j, c2)
                yield RUNNING, c2
            elif s == stop:
                self.reset_children(i, c2)
                yield stop, c2
            else:
                if s == SKIPPED:
                    self.halt_child(ks[idx], c2)
                yield from self._reactive(i, c2, idx + 1, all_skipped and s == SKIPPED, stop)

    def t_IfThenElse(self, i: int, c: TickState):
        c.st[i] = RUNNING
        ks = self.kids[i]
        branch = c.mem[i] or 0
        if branch:
            yield from self._branch(i, c, branch)
            return
        for s, c2 in self.execute(ks[0], c):
            if s == RUNNING:
                yield RUNNING, c2
            elif s == SUCCESS:
                c2.mem[i] = 1
                yield from self._branch(i, c2, 1)
            elif s == FAILURE and len(ks) == 3:
                c2.mem[i] = 2
                yield from self._branch(i, c2, 2)
            elif s == FAILURE:
                yield FAILURE, c2
            else:   # BT.CPP throws logic_error here (a skipped condition)
                raise self.fail(i, "its condition was skipped (BehaviorTree.CPP raises an error here)")

    def _branch(self, i: int, c: TickState, b: int):
        for s, c2 in self.execute(self.kids[i][b], c):
            if s != RUNNING:
                self.reset_children(i, c2)
                c2.mem[i] = None
            yield s, c2

    def t_WhileDoElse(self, i: int, c: TickState):
        c.st[i] = RUNNING
        ks = self.kids[i]
        for s, c2 in self.execute(ks[0], c):
            if s == RUNNING:
                yield RUNNING, c2
                continue
            if s == SUCCESS:
                if len(ks) == 3:
                    self.halt_child(ks[2], c2)
                outs = self.execute(ks[1], c2)
            elif s == FAILURE and len(ks) == 3:
                self.halt_child(ks[1], c2)
                outs = self.execute(ks[2], c2)
            elif s == FAILURE:
                outs = iter([(FAILURE, c2)])
            else:   # SKIPPED condition: BT.CPP returns IDLE, which its parent refuses
                raise self.fail(i, "its condition was skipped (BehaviorTree.CPP raises an error here)")
            for s2, c3 in outs:
                if s2 != RUNNING:
                    self.reset_children(i, c3)
                yield s2, c3

    def t_Parallel(self, i: int, c: TickState):
        ks = self.kids[i]
        s_raw = self._int_attr(i, "success_count", -1)
        need_s, need_f = _threshold(s_raw, len(ks)), _threshold(self._int_attr(i, "failure_count", 1), len(ks))
        c.st[i] = RUNNING
        done, ns, nf = c.mem[i] or (frozenset(), 0, 0)

        def go(j: int, c: TickState, done: frozenset, ns: int, nf: int, skipped: int):
            if j == len(ks):
                c.mem[i] = (done, ns, nf) if done or ns or nf else None
                yield (SKIPPED if skipped == len(ks) else RUNNING), c
                return
            outs = iter([(None, c)]) if j in done else self.execute(ks[j], c)
            for s, c2 in outs:
                d2, s2, f2, k2 = done, ns, nf, skipped
                if s == SKIPPED:
                    k2 += 1
                elif s == SUCCESS:
                    d2, s2 = done | {j}, ns + 1
                elif s == FAILURE:
                    d2, f2 = done | {j}, nf + 1
                if s2 >= need_s or (s_raw < 0 and s2 + k2 >= need_s):
                    c2.mem[i] = None
                    self.reset_children(i, c2)
                    yield SUCCESS, c2
                elif len(ks) - f2 < need_s or f2 == need_f:
                    c2.mem[i] = None
                    self.reset_children(i, c2)
                    yield FAILURE, c2
                else:
                    yield from go(j + 1, c2, d2, s2, f2, k2)

        yield from go(0, c, done, ns, nf, 0)

    def t_ParallelAll(self, i: int, c: TickState):
        ks = self.kids[i]
        need_f = _threshold(self._int_attr(i, "max_failures", 1), len(ks))
        c.st[i] = RUNNING
        done, nf = c.mem[i] or (frozenset(), 0)

        def go(j: int, c: TickState, done: frozenset, nf: int, skipped: int):
            if j == len(ks):
                if skipped == len(ks):
                    c.mem[i] = (done, nf) if done or nf else None
                    yield SKIPPED, c
                elif skipped + len(done) >= len(ks):
                    self.reset_children(i, c)
                    c.mem[i] = None
                    yield (FAILURE if nf >= need_f else SUCCESS), c
                else:
                    c.mem[i] = (done, nf) if done or nf else None
                    yield RUNNING, c
                return
            if j in done:
                yield from go(j + 1, c, done, nf, skipped)
                return
            for s, c2 in self.execute(ks[j], c):
                if s == SUCCESS:
                    yield from go(j + 1, c2, done | {j}, nf, skipped)
                elif s == FAILURE:
                    yield from go(j + 1, c2, done | {j}, nf + 1, skipped)
                else:
                    yield from go(j + 1, c2, done, nf, skipped + (s == SKIPPED))

        yield from go(0, c, done, nf, 0)

    def t_Switch(self, i: int, c: TickState):
        n, ks = self.nodes[i], self.kids[i]
        var = _text(self.read(i, "variable", c))
        match = len(ks) - 1
        for j in range(len(ks) - 1):
            key = f"case_{j + 1}"
            if key in n.attrs and _case_equal(var, _text(self.read(i, key, c))):
                match = j
                break
        running = -1 if c.mem[i] is None else c.mem[i]
        if running != -1 and running != match:
            self.halt_child(ks[running], c)
        for s, c2 in self.execute(ks[match], c):
            if s == SKIPPED:
                c2.mem[i] = None
            elif s == RUNNING:
                c2.mem[i] = match
            else:
                self.reset_children(i, c2)
                c2.mem[i] = None
            yield s, c2

    # decorators
    def _child(self, i: int, c: TickState) -> Iterator[tuple[str, TickState]]:
        return self.execute(self.kids[i][0], c)

    def t_Inverter(self, i: int, c: TickState):
        c.st[i] = RUNNING
        for s, c2 in self._child(i, c):
            yield {SUCCESS: FAILURE, FAILURE: SUCCESS}.get(s, s), c2

    def t_ForceSuccess(self, i: int, c: TickState):
        c.st[i] = RUNNING
        for s, c2 in self._child(i, c):
            yield (SUCCESS if s in DONE else s), c2

    def t_ForceFailure(self, i: int, c: TickState):
        c.st[i] = RUNNING
        for s, c2 in self._child(i, c):
            yield (FAILURE if s in DONE else s), c2

    def t_KeepRunningUntilFailure(self, i: int, c: TickState):
        c.st[i] = RUNNING
        for s, c2 in self._child(i, c):
            yield (FAILURE if s == FAILURE else RUNNING), c2   # SUCCESS and SKIPPED: RUNNING (BT.CPP)

    def t_SubTree(self, i: int, c: TickState):
        # subtree_node.cpp: a pass-through; its literal ports are in the initial blackboard (initial_bb)
        if c.st[i] == IDLE:
            c.st[i] = RUNNING
        yield from self._child(i, c)

    def t_Repeat(self, i: int, c: TickState):
        n = self._int_attr(i, "num_cycles", None)
        c.st[i] = RUNNING
        yield from self._repeat(i, c, c.mem[i] or 0, n)

    def _repeat(self, i: int, c: TickState, count: int, n: int):
        if not (count < n or n == -1):
            c.mem[i] = None
            yield SUCCESS, c
            return
        ch = self.kids[i][0]
        prev = c.st[ch]
        for s, c2 in self.execute(ch, c):
            if s == SUCCESS:
                # the count only matters below a finite num_cycles (-1: the state stays finite)
                count2 = count + 1 if n != -1 else 0
                self.halt_child(ch, c2)
                c2.mem[i] = count2 or None
                if prev == IDLE and (count2 < n or n == -1):
                    yield RUNNING, c2   # the wake-up signal
                else:
                    yield from self._repeat(i, c2, count2, n)
            elif s == FAILURE:
                c2.mem[i] = None
                self.halt_child(ch, c2)
                yield FAILURE, c2
            elif s == RUNNING:
                c2.mem[i] = count or None
                yield RUNNING, c2
            else:
                self.halt_child(ch, c2)
                c2.mem[i] = count or None
                yield SKIPPED, c2

    def t_RetryUntilSuccessful(self, i: int, c: TickState):
        n = self._int_attr(i, "num_attempts", None)
        c.st[i] = RUNNING
        yield from self._retry(i, c, c.mem[i] or 0, n)

    def _retry(self, i: int, c: TickState, count: int, n: int):
        if not (count < n or n == -1):
            c.mem[i] = None
            yield FAILURE, c
            return
        ch = self.kids[i][0]
        prev = c.st[ch]
        for s, c2 in self.execute(ch, c):
            if s == FAILURE:
                count2 = count + 1 if n != -1 else 0
                self.halt_child(ch, c2)
                c2.mem[i] = count2 or None
                if prev == IDLE and (count2 < n or n == -1):
                    yield RUNNING, c2   # the wake-up signal
                else:
                    yield from self._retry(i, c2, count2, n)
            elif s == SUCCESS:
                c2.mem[i] = None
                self.halt_child(ch, c2)
                yield SUCCESS, c2
            elif s == RUNNING:
                c2.mem[i] = count or None
                yield RUNNING, c2
            else:
                self.halt_child(ch, c2)
                c2.mem[i] = count or None
                yield SKIPPED, c2

    def t_RunOnce(self, i: int, c: TickState):
        skip = self.nodes[i].attrs.get("then_skip", "true").strip().lower() in ("true", "1")
        if c.mem[i] is not None:   # already ticked: its status once, or SKIPPED
            yield (SKIPPED if skip else c.mem[i]), c
            return
        c.st[i] = RUNNING
        for s, c2 in self._child(i, c):
            if s in DONE:
                c2.mem[i] = s
                self.halt_child(self.kids[i][0], c2)
            yield s, c2

    def t_Precondition(self, i: int, c: TickState):
        if not c.mem[i]:   # _children_running survives a halt, as in BT.CPP
            if not self.cond(i, "if", c):
                yield self.nodes[i].attrs.get("else", FAILURE), c
                return
            c.mem[i] = True
        for s, c2 in self._child(i, c):
            if s in DONE:
                self.halt_child(self.kids[i][0], c2)
                c2.mem[i] = None
            yield s, c2

    def t_Delay(self, i: int, c: TickState):
        # memory: None (not started), False (waiting), True (expired: the child is ticked)
        if c.mem[i] is None:
            c.mem[i] = False
            c.st[i] = RUNNING
            yield RUNNING, c   # never expires in the tick it starts in
            return
        if c.mem[i] is False:
            a, b = _split(c, 2)
            yield RUNNING, a
            b.mem[i] = True
            c = b
        for s, c2 in self._child(i, c):
            if s in DONE:
                c2.mem[i] = None
                self.halt_child(self.kids[i][0], c2)
            yield s, c2

    def t_Timeout(self, i: int, c: TickState):
        # memory: None (not started), "armed" (the timer runs), "spent" (it fired while the child was not RUNNING)
        ch = self.kids[i][0]
        if c.mem[i] is None:
            c.mem[i] = "armed" if self._int_attr(i, "msec", None) > 0 else "spent"
            c.st[i] = RUNNING
            cs = [c]
        elif c.mem[i] == "armed":
            cs = _split(c, 2)
            fired = cs[1]
            if fired.st[ch] == RUNNING:   # the timer halts the child; this tick fails
                self.halt_child(ch, fired)
                fired.mem[i] = None
                yield FAILURE, fired
                cs = cs[:1]
            else:
                fired.mem[i] = "spent"
        else:
            cs = [c]
        for cc in cs:
            for s, c2 in self._child(i, cc):
                if s in DONE:
                    c2.mem[i] = None
                    self.halt_child(ch, c2)
                yield s, c2


def _pair(idx: int, skipped: int) -> tuple[int, int] | None:
    """A Sequence's or Fallback's memory; None for the initial (0, 0), so equal states have one key."""
    return None if idx == 0 and skipped == 0 else (idx, skipped)


def _threshold(t: int, n: int) -> int:
    """BehaviorTree.CPP's negative thresholds count from the number of children (-1: all)."""
    return max(n + t + 1, 0) if t < 0 else t


def _is_ref(raw: str) -> bool:
    s = raw.strip()
    return s.startswith("{") and s.endswith("}") and len(s) > 2


def _is_int(text: str) -> bool:
    return re.fullmatch(r"-?[0-9]+", text) is not None


def _literal(raw: str) -> Value:
    """A SetBlackboard literal for a new entry: true/false, a decimal integer, else the string itself (a target or
    enum name)."""
    s = raw.strip()
    if s in ("true", "false"):
        return s == "true"
    return int(s) if _is_int(s) else raw


def _text(v: Value) -> str:
    return ("true" if v else "false") if isinstance(v, bool) else str(v)


_REAL = re.compile(r"-?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?")
_FLOAT_EPS = float(np.finfo(np.float32).eps)


def _case_equal(a: str, b: str) -> bool:
    """``details::CheckStringEquality``: equal strings, else both integers and equal, else both reals within
    float epsilon (``std::from_chars`` forms: no leading '+')."""
    if a == b:
        return True
    if _is_int(a) and _is_int(b):
        if int(a) == int(b):
            return True
    return bool(_REAL.fullmatch(a) and _REAL.fullmatch(b) and abs(float(a) - float(b)) <= _FLOAT_EPS)
