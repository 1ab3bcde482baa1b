"""What a tree scenario asks to verify: the expanded tree, what its user node types do, the named targets.

``[behaviour]`` (``tree``, ``main``, ``start``, ``motion_failure``), ``[behaviour.motions]``,
``[behaviour.outcomes]`` and ``[targets]`` become one :class:`BehaviourSpec`, the input of the compiler
(:mod:`.compile`) and of the reference interpreter in the tests. Scenario keys are checked by
:func:`parse_behaviour` (a :class:`core.scenario.ScenarioError` naming the scenario file, the key and the
value); the tree against them by :func:`check_tree` (a :class:`BehaviourError` naming the XML file and line).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .tree import BehaviourError, BtNode
from .xml import BUILTINS, load_tree

#: the keys of the tree form of [behaviour]
TREE_KEYS = ("tree", "main", "start", "motion_failure", "blackboard", "motions", "outcomes")
PATHS = ("linear", "joint")
OUTCOMES = ("success", "failure", "any")
MOTION_FAILURES = ("never", "anywhere")
#: how the compiler keeps the blackboard (docs/behaviour.md, "The blackboard")
BLACKBOARDS = ("auto", "variables", "enumerated")


@dataclass
class MotionType:
    """A user node type that moves the robot (``[behaviour.motions] TYPE = {port, path}``)."""

    port: str        # the port naming the target (a target name, or ``{var}`` holding one)
    path: str        # "linear" (Cartesian straight line, the gripper) | "joint" (joint space, an arm)


@dataclass
class BehaviourSpec:
    """Everything the compiler needs.

    tree     : the expanded tree (:func:`core.behaviour.xml.load_tree`)
    motions  : node type -> its motion; outcomes: node type -> "success" | "failure" | "any"
    targets  : name -> (3,) metres (the gripper) or (D,) joint values (an arm)
    start    : the target the robot is at when the tree starts
    step     : ``[motion] step``, metres
    motion_failure : "never" | "anywhere" (a motion may stop at any pose and FAIL: a protective stop)
    blackboard : "auto" (the entries as model variables unless the explicit product is a much smaller model),
               "variables" (always, where they close), "enumerated" (the explicit product)
    sample   : (2, D) [here, target] -> (n, D) poses, both ends included; None: core.motion.sample_polyline
    point    : an arm's joints (n, D) -> tool positions (n, 3); None for the gripper
    """

    tree: BtNode
    motions: dict[str, MotionType]
    outcomes: dict[str, str]
    targets: dict[str, np.ndarray]
    start: str
    step: float
    motion_failure: str = "never"
    blackboard: str = "auto"
    sample: Callable[[np.ndarray], np.ndarray] | None = None
    point: Callable[[np.ndarray], np.ndarray] | None = None


def check_tree(tree: BtNode, motions: dict[str, MotionType], outcomes: dict[str, str]) -> None:
    """Every node type is built in, a motion or an outcome, and every motion node has its port.

    BehaviourError naming the node's file, line and path otherwise."""
    for n in tree.walk():
        if n.kind in motions:
            port = motions[n.kind].port
            if port not in n.attrs:
                raise BehaviourError(n.file, n.line, f"{n.kind} {n.path!r} needs the port {port!r} "
                                     f"([behaviour.motions] {n.kind} names it)")
        elif n.kind not in BUILTINS and n.kind != "SubTree" and n.kind not in outcomes:
            raise BehaviourError(n.file, n.line, f"node type {n.kind!r} ({n.path}) is neither built in nor listed "
                                 "in [behaviour.motions] or [behaviour.outcomes]")


def unused(tree: BtNode, motions: dict[str, MotionType], outcomes: dict[str, str]) -> list[str]:
    """Warnings: node types listed in [behaviour.motions] / [behaviour.outcomes] that no node of the tree has
    (a typo there would otherwise leave the tree's node unlisted, an error, or the entry silently unused)."""
    kinds = {n.kind for n in tree.walk()}
    return [f"behaviour.{table}.{k}: no node of this type in the tree" for table, listed in
            (("motions", motions), ("outcomes", outcomes)) for k in listed if k not in kinds]


def parse_behaviour(c: Any, beh: dict, targets_raw: Any, base_dir: Path, step: float, arm: Any = None
                    ) -> BehaviourSpec:
    """The tree form of ``[behaviour]`` and ``[targets]`` -> the spec (the tree loaded and checked).

    c : the scenario's checker (``core.scenario._Checker``: its errors name the scenario file and key);
    arm : the scenario's ArmBody, or None for the gripper (targets are then points)."""
    c.table(beh, "behaviour", TREE_KEYS)
    rel = c.string(c.required(beh, "behaviour", "tree"), "behaviour.tree", nonempty=True)
    xml = base_dir / rel
    if not xml.is_file():
        raise c.fail("behaviour.tree", rel, f"no such file {str(xml)!r}")
    main = c.string(beh["main"], "behaviour.main", nonempty=True) if "main" in beh else None
    failure = c.string(beh.get("motion_failure", "never"), "behaviour.motion_failure")
    if failure not in MOTION_FAILURES:
        raise c.fail("behaviour.motion_failure", failure, f"must be one of {', '.join(MOTION_FAILURES)}")
    blackboard = c.string(beh.get("blackboard", "auto"), "behaviour.blackboard")
    if blackboard not in BLACKBOARDS:
        raise c.fail("behaviour.blackboard", blackboard, f"must be one of {', '.join(BLACKBOARDS)}")
    motions = _motions(c, beh.get("motions", {}), arm)
    outcomes = _outcomes(c, beh.get("outcomes", {}), motions)
    targets = _targets(c, targets_raw, arm)
    start = c.string(c.required(beh, "behaviour", "start"), "behaviour.start", nonempty=True)
    if start not in targets:
        raise c.fail("behaviour.start", start, f"names no target (targets: {', '.join(sorted(targets))})")
    tree = load_tree(xml, main)
    check_tree(tree, motions, outcomes)
    sample = point = None
    if arm is not None:
        s = arm.sampling(step)
        sample, point = s["sample"], s["point"]
    return BehaviourSpec(tree, motions, outcomes, targets, start, step, failure, blackboard, sample, point)


def _motions(c: Any, raw: Any, arm: Any) -> dict[str, MotionType]:
    table = c.table(raw, "behaviour.motions", tuple(raw) if isinstance(raw, dict) else ())
    out: dict[str, MotionType] = {}
    for kind, v in table.items():
        key = f"behaviour.motions.{kind}"
        _user_type(c, kind, key, v)
        t = c.table(v, key, ("port", "path"))
        port = c.string(c.required(t, key, "port"), f"{key}.port", nonempty=True)
        path = c.string(t.get("path", "joint" if arm is not None else "linear"), f"{key}.path")
        if path not in PATHS:
            raise c.fail(f"{key}.path", path, f"must be one of {', '.join(PATHS)}")
        if path == "joint" and arm is None:
            raise c.fail(f"{key}.path", path, "joint-space motion needs an arm ([robot] urdf); the gripper moves "
                         "linear")
        if path == "linear" and arm is not None:
            raise c.fail(f"{key}.path", path, "a straight Cartesian line for an arm is not supported (it needs "
                         "inverse kinematics); use path = \"joint\"")
        out[kind] = MotionType(port, path)
    return out


def _outcomes(c: Any, raw: Any, motions: dict[str, MotionType]) -> dict[str, str]:
    table = c.table(raw, "behaviour.outcomes", tuple(raw) if isinstance(raw, dict) else ())
    out: dict[str, str] = {}
    for kind, v in table.items():
        key = f"behaviour.outcomes.{kind}"
        _user_type(c, kind, key, v)
        if kind in motions:
            raise c.fail(key, v, f"{kind!r} is also in [behaviour.motions]")
        s = c.string(v, key)
        if s not in OUTCOMES:
            raise c.fail(key, s, f"must be one of {', '.join(OUTCOMES)}")
        out[kind] = s
    return out


def _user_type(c: Any, kind: str, key: str, v: Any) -> None:
    if kind in BUILTINS or kind == "SubTree":
        raise c.fail(key, v, f"{kind!r} is a built-in node; only user node types are listed here")
    if not kind.replace("_", "a").isalnum() or not kind[:1].isalpha():
        raise c.fail(key, v, f"{kind!r} is not a node type name")


def _targets(c: Any, raw: Any, arm: Any) -> dict[str, np.ndarray]:
    """[targets]: name -> [x, y, z] metres (the gripper) or {joints = [...]} in the URDF's joint order (an arm)."""
    if raw is None:
        raise c.fail("targets", None, "missing (required with [behaviour] tree): name = [x, y, z]")
    table = c.table(raw, "targets", tuple(raw) if isinstance(raw, dict) else ())
    if not table:
        raise c.fail("targets", table, "needs at least one target")
    out: dict[str, np.ndarray] = {}
    for name, v in table.items():
        key = f"targets.{name}"
        if "'" in name:
            raise c.fail(key, v, "a target name cannot hold a quote (scripts name targets as 'strings')")
        if arm is None:
            if isinstance(v, dict):
                raise c.fail(key, v, "joint targets need an arm ([robot] urdf); the gripper's target is [x, y, z]")
            out[name] = np.array(c.coordinate(v, key), dtype=float)
            continue
        if not isinstance(v, dict):
            raise c.fail(key, v, "an arm's target is {joints = [...]} (Cartesian targets need inverse kinematics)")
        t = c.table(v, key, ("joints",))
        names = arm.arm.joints
        vals = c.list_(c.required(t, key, "joints"), f"{key}.joints")
        if len(vals) != len(names):
            raise c.fail(f"{key}.joints", vals, f"needs {len(names)} values, one per actuated joint "
                         f"({', '.join(names)})")
        q = np.array([c.number(x, f"{key}.joints[{i}]") for i, x in enumerate(vals)], dtype=float)
        from ..robot.trajectory import check_limits
        check_limits(arm.arm, q[None, :], f"{key}.joints", c.file)
        out[name] = q
    return out
