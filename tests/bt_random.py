"""Random behaviour trees for the cross-check: BehaviorTree.CPP v4 XML text plus the BehaviourSpec fields.

Every supported node type (issue 12's list) can appear: the controls, the decorators, the built-in leaves,
motion nodes (``MoveL``, to a named target or ``{goal}``), outcome leaves with random ``[behaviour.outcomes]``,
scripts over a small blackboard (``n`` an int kept in 0..2, ``flag`` a bool, ``goal`` a target name, ``mode``
an int in 1..3), the pre/post-condition attributes, and SubTrees (remapped, ``_autoremap``, literal ports, some
in an ``<include>``d file) so the front end is exercised. Four targets at fixed positions with a coarse step
make 2-4 poses per motion.

Left out by design: two motions under one Parallel (an error, tested on its own), a root that can be SKIPPED,
and a SKIPPED condition under IfThenElse / WhileDoElse (a LogicError in BehaviorTree.CPP).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

import numpy as np

if TYPE_CHECKING:
    from voxcegar.core.behaviour.spec import BehaviourSpec

#: (3,) metres; from home, a is 3 poses away at the step, b 4, c 2
TARGETS = {"home": (0.0, 0.0, 0.0), "a": (0.3, 0.0, 0.0), "b": (0.3, 0.2, 0.0), "c": (0.0, 0.2, 0.0)}
STEP = 0.1
OUTCOME_TYPES = ("IsClear", "IsHeld", "Grip", "Jammed")
INIT = "n := 0; flag := false; goal := 'a'; mode := 1"

#: scripts that change the blackboard, with the names they use; ints stay in their small ranges
SCRIPTS = (("n := n < 2 ? n + 1 : 0", {"n"}), ("flag := !flag", {"flag"}), ("goal := 'b'", {"goal"}),
           ("goal := flag ? 'c' : 'a'", {"goal", "flag"}), ("mode := mode < 3 ? mode + 1 : 1", {"mode"}),
           ("flag := n == 1", {"flag", "n"}), ("n := 0", {"n"}), ("goal := 'home'", {"goal"}),
           ("@n := @n < 2 ? @n + 1 : 0", {"@n"}), ("@flag := !@flag", {"@flag"}))
#: boolean conditions, with the names they read
CONDITIONS = (("flag", {"flag"}), ("n < 2", {"n"}), ("n == 1", {"n"}), ("!flag && n != 2", {"flag", "n"}),
              ("goal == 'a'", {"goal"}), ("mode == 2", {"mode"}), ("goal != 'b' || flag", {"goal", "flag"}),
              ("@flag", {"@flag"}), ("@n == 1 || goal == 'c'", {"@n", "goal"}))
#: ``@x``: the root blackboard's x, from any SubTree
ROOT_VARS = frozenset({"@n", "@flag"})
ALL_VARS = frozenset({"n", "flag", "goal", "mode"}) | ROOT_VARS

CONTROLS = ("Sequence", "SequenceWithMemory", "ReactiveSequence", "Fallback", "ReactiveFallback",
            "IfThenElse", "WhileDoElse", "Parallel", "ParallelAll", "Switch2", "Switch3")
DECORATORS = ("Inverter", "ForceSuccess", "ForceFailure", "Repeat", "RetryUntilSuccessful",
              "KeepRunningUntilFailure", "RunOnce", "Delay", "Timeout", "Precondition")


@dataclass
class El:
    """An XML element to write."""

    tag: str
    attrs: dict[str, str] = field(default_factory=dict)
    children: list[El] = field(default_factory=list)
    moving: bool = False   # a SubTree call whose tree moves the robot

    def moves(self) -> bool:
        return self.tag == "MoveL" or self.moving or any(c.moves() for c in self.children)

    def xml(self, indent: int = 0) -> str:
        pad = "  " * indent
        attrs = "".join(f" {k}={quoteattr(v)}" for k, v in self.attrs.items())
        if not self.children:
            return f"{pad}<{self.tag}{attrs}/>\n"
        inner = "".join(c.xml(indent + 1) for c in self.children)
        return f"{pad}<{self.tag}{attrs}>\n{inner}{pad}</{self.tag}>\n"

    def size(self) -> int:
        return 1 + sum(c.size() for c in self.children)


@dataclass
class RandomCase:
    """One random tree: the XML files (name -> text; ``main.xml`` is the main one) and the spec fields."""

    files: dict[str, str]
    outcomes: dict[str, str]
    motion_failure: str
    seed: int
    motions: dict[str, tuple[str, str]] = field(default_factory=lambda: {"MoveL": ("target", "linear")})
    targets: dict[str, tuple[float, ...]] = field(default_factory=lambda: dict(TARGETS))
    start: str = "home"
    step: float = STEP

    def write(self, folder: Path) -> Path:
        for name, text in self.files.items():
            (folder / name).write_text(text)
        return folder / "main.xml"

    def spec(self, folder: Path, arm: bool = False) -> BehaviourSpec:
        """Write the files into ``folder`` and load them through the front end (core.behaviour.xml).

        arm: the targets' first two coordinates are the joint angles (radians) of a planar two-link arm
        (:func:`planar_arm`), the motions joint-space paths at ``step`` radians, positions its tool point."""
        from voxcegar.core.behaviour.spec import BehaviourSpec, MotionType
        from voxcegar.core.behaviour.xml import load_tree
        from voxcegar.core.motion import sample_polyline

        tree = load_tree(self.write(folder))
        motions = {k: MotionType(p, "joint" if arm else m) for k, (p, m) in self.motions.items()}
        targets = {k: np.array(v[:2] if arm else v, dtype=float) for k, v in self.targets.items()}
        step = self.step
        return BehaviourSpec(tree=tree, motions=motions, outcomes=dict(self.outcomes), targets=targets,
                             start=self.start, step=step, motion_failure=self.motion_failure,
                             sample=(lambda w: sample_polyline(w, step)) if arm else None,
                             point=planar_arm if arm else None)


def planar_arm(q: np.ndarray) -> np.ndarray:
    """(n, 2) joint angles, radians -> (n, 3) tool points, metres, of links 0.5 m and 0.4 m in the z = 0 plane."""
    q = np.asarray(q, dtype=float)
    a, b = q[:, 0], q[:, 0] + q[:, 1]
    return np.stack([0.5 * np.cos(a) + 0.4 * np.cos(b), 0.5 * np.sin(a) + 0.4 * np.sin(b), np.zeros(len(q))], axis=1)


class _Gen:
    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.subtrees: list[tuple[str, frozenset[str]]] = []   # (ID, its ports)

    def pick(self, seq):  # type: ignore[no-untyped-def]
        return seq[int(self.rng.integers(len(seq)))]

    def p(self, prob: float) -> bool:
        return bool(self.rng.random() < prob)

    def script(self, names: frozenset[str]) -> str:
        return self.pick([c for c, v in SCRIPTS if v <= names])

    def condition(self, names: frozenset[str]) -> str:
        return self.pick([c for c, v in CONDITIONS if v <= names])

    def decorate(self, el: El, names: frozenset[str]) -> El:
        """Maybe a pre- or post-condition attribute."""
        if self.p(0.12):
            el.attrs[self.pick(("_skipIf", "_successIf", "_failureIf", "_while"))] = self.condition(names)
        if self.p(0.1):
            el.attrs[self.pick(("_onSuccess", "_onFailure", "_onHalted", "_post"))] = self.script(names)
        return el

    def leaf(self, names: frozenset[str], motion: bool, condition: bool = False) -> El:
        """A leaf; ``condition``: one that never is SKIPPED (no pre-conditions) for IfThenElse / WhileDoElse."""
        kinds = ["outcome", "outcome", "ScriptCondition", "AlwaysSuccess", "AlwaysFailure"]
        if not condition:
            kinds += ["outcome", "Script", "Script", "Sleep", "SetBlackboard"]
            if self.subtrees:
                kinds += ["SubTree"]
        if motion:
            kinds += ["MoveL"] * (2 if condition else 4)
        kind = self.pick(kinds)
        if kind == "outcome":
            el = El(self.pick(OUTCOME_TYPES))
        elif kind == "MoveL":
            use_goal = "goal" in names and self.p(0.4)
            el = El("MoveL", {"target": "{goal}" if use_goal else self.pick(tuple(TARGETS))})
        elif kind == "Script":
            el = El("Script", {"code": self.script(names)})
        elif kind == "ScriptCondition":
            el = El("ScriptCondition", {"code": self.condition(names)})
        elif kind == "SetBlackboard":
            if "goal" not in names:
                return El("AlwaysSuccess")
            el = El("SetBlackboard", {"output_key": "goal", "value": self.pick(tuple(TARGETS))})
        elif kind == "Sleep":
            el = El("Sleep", {"msec": self.pick(("100", "100", "0"))})
        elif kind == "SubTree":
            return self.subtree_call(names, motion)
        else:
            el = El(kind)
        return el if condition else self.decorate(el, names)

    def subtree_call(self, names: frozenset[str], motion: bool) -> El:
        options = [(i, p) for i, p in self.subtrees if motion or not self._moves[i]]
        if not options:
            return El("AlwaysSuccess")
        sid, ports = self.pick(options)
        el = El("SubTree", {"ID": sid}, moving=self._moves[sid])
        if names == ALL_VARS and self.p(0.4):
            el.attrs["_autoremap"] = "true"
            return el
        for port in sorted(ports):
            if port == "goal" and self.p(0.3):
                el.attrs["goal"] = self.pick(tuple(TARGETS))   # a literal port: the front end's _init
            elif port in names:
                el.attrs[port] = "{" + port + "}"
            elif port == "goal":
                el.attrs["goal"] = self.pick(tuple(TARGETS))
            else:
                return El("AlwaysSuccess")
        return el

    def node(self, depth: int, names: frozenset[str], motion: bool = True, top: bool = False) -> El:
        if depth <= 0 or (not top and self.p(0.25)):
            return self.leaf(names, motion)
        if depth >= 2 and self.p(0.1):
            return self.pattern(depth, names, motion)
        if self.p(0.35):
            return self.decorate(self.decorator(depth, names, motion), names)
        return self.decorate(self.control(depth, names, motion), names)

    def pattern(self, depth: int, names: frozenset[str], motion: bool) -> El:
        """A shape where memory meets halting (rare by chance), filled at random: a node with memory (a
        SequenceWithMemory, a Precondition, a Switch whose variable a guard changes) under a reactive guard,
        retried so that it is ticked again after the halt."""
        def body() -> El:   # mostly a motion: something that runs over several ticks
            if motion and self.p(0.6):
                return El("MoveL", {"target": self.pick(tuple(TARGETS))})
            return self.node(depth - 2, names, motion)

        guard = self.leaf(names, False, condition=True)
        shape = self.pick(("memory", "precondition", "switch"))
        if shape == "memory":
            inner = El("SequenceWithMemory", {}, [body(), body()])
        elif shape == "precondition":
            cond, read = self.pick([(c, v) for c, v in CONDITIONS if v <= names])
            # the script in the child changes what the condition reads, so re-evaluating it would matter
            script = self.pick([c for c, v in SCRIPTS if v <= names and v & read] or [self.script(names)])
            inner = El("Precondition", {"if": cond, "else": "FAILURE"},
                       [El("Sequence", {}, [El("Script", {"code": script}), body()])])
        else:
            names_ok = "mode" in names
            guard = El("Script", {"code": self.script(frozenset({"mode"}) if names_ok else names)})
            inner = El("Switch2", {"variable": "{mode}", "case_1": "1", "case_2": "2"} if names_ok else
                       {"variable": "{goal}", "case_1": "a", "case_2": "b"}, [body(), body(), body()])
        reactive = El(self.pick(("ReactiveSequence", "ReactiveFallback")), {}, [guard, inner])
        return El("RetryUntilSuccessful", {"num_attempts": str(self.pick((2, 3)))}, [reactive])

    def decorator(self, depth: int, names: frozenset[str], motion: bool) -> El:
        kind = self.pick(DECORATORS)
        child = self.node(depth - 1, names, motion)
        el = El(kind, {}, [child])
        if kind == "Repeat":
            el.attrs["num_cycles"] = str(self.pick((1, 2, 3, -1, 0)))
        elif kind == "RetryUntilSuccessful":
            el.attrs["num_attempts"] = str(self.pick((1, 2, 3, -1, 0)))
        elif kind == "Delay":
            el.attrs["delay_msec"] = "100"
        elif kind == "Timeout":
            el.attrs["msec"] = self.pick(("100", "100", "0"))   # 0: no timer
        elif kind == "RunOnce":
            el.attrs["then_skip"] = self.pick(("true", "false"))
        elif kind == "Precondition":
            el.attrs["if"] = self.condition(names)
            el.attrs["else"] = self.pick(("FAILURE", "SUCCESS", "SKIPPED", "RUNNING"))
        return el

    def control(self, depth: int, names: frozenset[str], motion: bool) -> El:
        kind = self.pick(CONTROLS)
        if kind in ("IfThenElse", "WhileDoElse"):
            cond = self.leaf(names, motion, condition=True)
            n = self.pick((1, 2))
            return El(kind, {}, [cond] + [self.node(depth - 1, names, motion) for _ in range(n)])
        if kind.startswith("Switch"):
            cases = int(kind[len("Switch"):])
            if "flag" in names and self.p(0.15):
                attrs = {"variable": "{flag}", "case_1": "true", "case_2": "false", "case_3": "x"}
                attrs = {k: v for k, v in attrs.items() if k == "variable" or int(k[5:]) <= cases}
            elif "mode" in names and (self.p(0.6) or "goal" not in names):
                attrs = {"variable": "{mode}", **{f"case_{i}": str(i) for i in range(1, cases + 1)}}
            elif "goal" in names:
                attrs = {"variable": "{goal}",
                         **{f"case_{i}": t for i, t in enumerate(("a", "b", "c")[:cases], start=1)}}
            else:
                kind = "Sequence"
                attrs = {}
            count = cases + 1 if kind.startswith("Switch") else 2
            return El(kind, attrs, [self.node(depth - 1, names, motion) for _ in range(count)])
        count = self.pick((2, 2, 3))
        if kind in ("Parallel", "ParallelAll"):
            children: list[El] = []
            for _ in range(count):   # at most one child that moves: two motions at once is an error
                children.append(self.node(depth - 1, names, motion and not any(c.moves() for c in children)))
            if kind == "Parallel":
                attrs = {"success_count": str(self.pick((-1, 1, count))),
                         "failure_count": str(self.pick((1, -1, count)))}
            else:
                attrs = {"max_failures": str(self.pick((1, -1, count)))}
            return El(kind, attrs, children)
        if kind.startswith("Reactive") and self.p(0.6):
            # the reactive pattern: a guard re-ticked before a running child, or a script changing an entry
            # the later children read (a Switch's variable, a _while, a target)
            guard = self.leaf(names, False, condition=True) if self.p(0.6) else El("Script", {"code": self.script(names)})
            return El(kind, {}, [guard] + [self.node(depth - 1, names, motion) for _ in range(count - 1)])
        return El(kind, {}, [self.node(depth - 1, names, motion) for _ in range(count)])

    _moves: dict[str, bool]


def _tree_xml(tid: str, body: El) -> str:
    return f'  <BehaviorTree ID="{tid}">\n{body.xml(2)}  </BehaviorTree>\n'


def random_case(seed: int, depth: int = 3, max_nodes: int = 14) -> RandomCase:
    """The random tree of ``seed``: a main tree (an init Script, then a random body) and 0-2 SubTrees, one
    maybe in an included file; at most ``max_nodes`` nodes in the main body."""
    rng = np.random.default_rng(seed)
    gen = _Gen(rng)
    gen._moves = {}
    sub_xml: list[str] = []
    for i in range(int(rng.integers(0, 3))):
        sid = f"Sub{i + 1}"
        ports = frozenset({"goal"} | ({"flag"} if gen.p(0.5) else set()))
        # a subtree's body uses its ports only (any other name would be its own unset entry)
        body = gen.node(2, ports | ROOT_VARS, top=True)
        gen._moves[sid] = body.moves()
        sub_xml.append(_tree_xml(sid, body))
        gen.subtrees.append((sid, ports))
    while True:
        body = gen.node(depth, ALL_VARS, top=True)
        if body.size() <= max_nodes:
            break
    root = El("Sequence", {}, [El("Script", {"code": INIT}), body])
    include = ""
    files: dict[str, str] = {}
    if sub_xml and gen.p(0.5):
        files["subtrees.xml"] = f'<root BTCPP_format="4">\n{sub_xml[0]}</root>\n'
        sub_xml = sub_xml[1:]
        include = '  <include path="subtrees.xml"/>\n'
    files["main.xml"] = (f'<root BTCPP_format="4" main_tree_to_execute="MainTree">\n{include}'
                         f'{_tree_xml("MainTree", root)}{"".join(sub_xml)}</root>\n')
    outcomes = {t: gen.pick(("any", "any", "any", "any", "success", "failure")) for t in OUTCOME_TYPES}
    failure = "anywhere" if gen.p(0.3) else "never"
    return RandomCase(files, outcomes, failure, seed, start=gen.pick(tuple(TARGETS)))
