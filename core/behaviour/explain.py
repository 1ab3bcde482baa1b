"""A tree counterexample in words: which branch ran the colliding motion, and why.

The events are :meth:`CompiledBehaviour.behaviour_of`'s (``{node, status, pose}``, one tick's events share
``pose``); the tree gives each path its node, kind and ancestors. The explanation is what BehaviorTree.CPP's
rules make certain: a Fallback ticks a child only after every child before it failed, an IfThenElse runs its
second child when the condition succeeded and its third when it failed; the leaves that returned a status in the
tick the motion started show what made it so.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .tree import BtNode

#: controls that run a later child because the earlier ones failed
_RECOVERY = ("Fallback", "ReactiveFallback")
_CHOICE = ("IfThenElse", "WhileDoElse")
_VERB = {"SUCCESS": "succeeded", "FAILURE": "failed", "RUNNING": "was running", "SKIPPED": "was skipped"}


def _label(n: BtNode) -> str:
    return n.kind if n.name == n.kind else f"{n.kind} {n.name!r}"


def motion_run(events: Sequence[dict], motion: str) -> int | None:
    """Index of the event where the last run of ``motion`` (a node path) started, or None if it never ran.

    A run is the streak of consecutive ticks in which the motion returned RUNNING (a halt or its end breaks it,
    also an end and a new start in one tick, as under a retry); the events of one tick share their ``pose``."""
    ticks: list[list[int]] = []
    for i, e in enumerate(events):
        if ticks and events[ticks[-1][0]]["pose"] == e["pose"]:
            ticks[-1].append(i)
        else:
            ticks.append([i])
    start = None
    for t in reversed(ticks):
        mine = [i for i in t if events[i]["node"] == motion and events[i]["status"] == "RUNNING"]
        if not mine:
            if start is None:
                continue  # after the run (the motion's last tick may be followed by others)
            break
        start = mine[0]
        if any(events[i]["node"] == motion and events[i]["status"] != "RUNNING" for i in t if i < start):
            break  # it ended (failed, succeeded) and started again in this tick
    return start


def branch_words(events: Sequence[dict], tree: BtNode, motion: str, target: str | None = None) -> str | None:
    """"Inverter 'no_human_near' failed (IsHumanNear succeeded), so Fallback 'wait_for_human' ran MoveL 'retreat'
    (target=wait_pose)": why the branch holding ``motion`` (a node path) ran; None if the motion is unknown.

    target : what the motion moved to, as shown (``target=wait_pose``), or None."""
    nodes = {n.path: n for n in tree.walk()}
    parent = {c.path: n for n in tree.walk() for c in n.children}
    m = nodes.get(motion)
    at = motion_run(events, motion)
    if m is None or at is None:
        return None
    tick = events[at]["pose"]
    lo = at
    while lo > 0 and events[lo - 1]["pose"] == tick:
        lo -= 1
    before = events[lo:at]  # the leaves that returned in the motion's first tick, before it
    reasons: list[str] = []
    ran_by: BtNode | None = None
    child = m
    while child.path in parent:
        a = parent[child.path]
        k = a.children.index(child)
        if a.kind in _RECOVERY and k > 0:
            reasons.insert(0, ", ".join(_failed(p, before) for p in a.children[:k]))
            ran_by = ran_by or a
        elif a.kind in _CHOICE and k > 0:
            cond = a.children[0]
            reasons.insert(0, _with(cond, "succeeded" if k == 1 else "failed", before))
            ran_by = ran_by or a
        elif a.kind == "RetryUntilSuccessful":
            # a failure inside it in the motion's first tick: the retry ticked its child again in that tick
            failed = [e for e in before if e["status"] == "FAILURE" and e["node"].startswith(a.path + "/")]
            if failed:
                reasons.insert(0, f"{failed[-1]['node'].rsplit('/', 1)[-1]} failed, so {_label(a)} tried again")
        child = a
    head = ran_by or parent.get(m.path)
    shown = _label(m) + (f" ({target})" if target else "")
    ran = f"{_label(head)} ran {shown}" if head is not None else f"{shown} ran"
    return f"{'; '.join(reasons)}, so {ran}" if reasons else ran


def _failed(n: BtNode, before: Sequence[dict]) -> str:
    return _with(n, "failed", before)


def _with(n: BtNode, verb: str, before: Sequence[dict]) -> str:
    """``n`` did ``verb``; for an inner node, with the statuses its leaves returned in that tick."""
    inside = [e for e in before if e["node"] == n.path or e["node"].startswith(n.path + "/")]
    if len(inside) == 1 and inside[0]["node"] == n.path:
        return f"{_label(n)} {_VERB.get(inside[0]['status'], verb)}"
    leaves = ", ".join(f"{e['node'].rsplit('/', 1)[-1]} {_VERB.get(e['status'], e['status'])}" for e in inside)
    return f"{_label(n)} {verb}" + (f" ({leaves})" if leaves else "")


def motion_distance(steps: Sequence[dict[str, Any]], k: int, position: Sequence[float]) -> tuple[float, int]:
    """(metres the robot moved on the contact's motion before the contact, the step where that motion started).

    steps : the counterexample's steps ({pose, segment, position}); k : the contact's step (from k - 1 to k);
    position : the contact point. A tree's motion starts wherever the robot was, so this is the distance along
    the run, not along a fixed polyline."""
    import numpy as np
    seg = steps[k]["segment"]
    j = k
    while j > 0 and steps[j - 1]["segment"] == seg:
        j -= 1
    pts = [np.asarray(s["position"], dtype=float) for s in steps[max(j - 1, 0):k]]
    pts.append(np.asarray(position, dtype=float))
    d = sum(float(np.linalg.norm(b - a)) for a, b in zip(pts[:-1], pts[1:], strict=True))
    return d, max(j - 1, 0)
