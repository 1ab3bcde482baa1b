"""Joint-space motions: waypoints from a CSV file, their limit check, and poses sampled along them.

Sampling is core/motion.py's polyline sampling in joint space, with each edge's length measured by the motion
bound (core/robot/kinematics.py): no collision point moves more than ``step`` between consecutive poses.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..motion import MotionError
from .urdf import Arm

__all__ = ["TIME_COLUMNS", "read_joints_csv", "check_limits", "sample_joint_path", "count_joint_poses"]

#: header names of an optional time column, ignored (the motion is geometric)
TIME_COLUMNS = ("time", "time_from_start", "t")

#: slack on joint limits, radians or metres (limits printed with 11 digits, float rounding)
LIMIT_SLACK = 1e-12


def read_joints_csv(path: Path, joints: list[str], source: str) -> np.ndarray:
    """A CSV of waypoints -> (k, D) float, columns in the order of ``joints`` (radians, metres).

    The header names every joint of ``joints`` once, in any order, and at most one time column (ignored);
    then one row per waypoint. ``source`` names the file in messages."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = [(i, r) for i, r in enumerate(csv.reader(fh), start=1) if any(c.strip() for c in r)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise MotionError(f"{source}: cannot read the joints CSV: {exc}") from None
    if not rows:
        raise MotionError(f"{source}: empty joints CSV (a header of joint names is needed: {', '.join(joints)})")
    line, header = rows[0]
    header = [h.strip() for h in header]
    for c, h in enumerate(header, start=1):
        if h not in joints and h not in TIME_COLUMNS:
            raise MotionError(f"{source}: row {line}, column {c}: {h!r} is not a joint of the arm "
                              f"({', '.join(joints)}) nor a time column ({', '.join(TIME_COLUMNS)})")
        if header.index(h) != c - 1:
            raise MotionError(f"{source}: row {line}, column {c}: {h!r} appears twice in the header")
    if sum(h in TIME_COLUMNS for h in header) > 1:
        raise MotionError(f"{source}: row {line}: more than one time column in the header: {header}")
    missing = [j for j in joints if j not in header]
    if missing:
        raise MotionError(f"{source}: row {line}: the header has no column for joint(s) {', '.join(missing)}")
    cols = [header.index(j) for j in joints]
    if len(rows) == 1:
        raise MotionError(f"{source}: no waypoint after the header")
    out = np.empty((len(rows) - 1, len(joints)))
    for k, (line, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise MotionError(f"{source}: row {line}: {len(row)} fields, the header has {len(header)}")
        for d, c in enumerate(cols):
            try:
                out[k, d] = float(row[c])
            except ValueError:
                out[k, d] = math.nan
            if not math.isfinite(out[k, d]):
                raise MotionError(f"{source}: row {line}, column {header[c]!r}: {row[c].strip()!r} is not a "
                                  f"finite number")
    return out


def check_limits(arm: Arm, q: np.ndarray, key: str, source: str) -> None:
    """Every waypoint of (k, D) ``q`` within [lower, upper] (+- LIMIT_SLACK), or a MotionError naming
    ``key[i]``, the joint, its value and its limits."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != arm.dof:
        raise MotionError(f"{source}: {key}: each waypoint needs {arm.dof} joint values "
                          f"({', '.join(arm.joints)}), got shape {q.shape}")
    bad = ~np.isfinite(q) | (q < arm.lower - LIMIT_SLACK) | (q > arm.upper + LIMIT_SLACK)
    if bad.any():
        i, d = (int(a) for a in np.argwhere(bad)[0])
        raise MotionError(f"{source}: {key}[{i}]: joint {arm.joints[d]!r} = {float(q[i, d])!r} is outside its "
                          f"limits [{float(arm.lower[d])!r}, {float(arm.upper[d])!r}]")


def _parts(waypoints: np.ndarray, coeff_max: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Per edge: (moves (e,) bool, parts (e,) float); float so that a tiny step compares instead of overflowing."""
    w = np.asarray(waypoints, dtype=float)
    dq = np.abs(np.diff(w, axis=0))
    bound = dq @ np.asarray(coeff_max, dtype=float)
    with np.errstate(over="ignore", divide="ignore"):
        parts = np.maximum(1.0, np.ceil(bound / step - 1e-9))
    return np.asarray(dq.any(axis=1), dtype=bool), parts


def count_joint_poses(waypoints: np.ndarray, coeff_max: np.ndarray, step: float) -> int:
    """How many poses :func:`sample_joint_path` makes, without making them (a tiny step must be refused, not
    exhaust memory)."""
    moves, parts = _parts(waypoints, coeff_max, step)
    n = 1.0 + float(parts[moves].sum())
    return int(n) if n <= 2**62 else 2**62


def sample_joint_path(waypoints: np.ndarray, coeff_max: np.ndarray, step: float) -> np.ndarray:
    """(k, D) waypoints -> (n, D) poses such that no collision point moves more than ``step`` metres between two
    consecutive ones.

    coeff_max : (D,) the largest motion coefficient of each joint over the arm's collision points
                (:func:`~voxcegar.core.robot.kinematics.coefficient_max`)

    Every waypoint is a pose; edge q_i -> q_i+1 is cut into m = max(1, ceil(coeff_max @ |dq| / step)) equal
    parts. A repeated waypoint gives no extra pose."""
    w = np.asarray(waypoints, dtype=float)
    moves, parts = _parts(w, coeff_max, step)
    out = [w[:1]]
    for a, b, go, m in zip(w[:-1], w[1:], moves, parts, strict=True):
        if go:
            t = np.arange(1, int(m) + 1, dtype=float)[:, None] / m
            poses = a + t * (b - a)
            poses[-1] = b  # exactly the waypoint (a + 1 * (b - a) may round off it)
            out.append(poses)
    return np.concatenate(out)
