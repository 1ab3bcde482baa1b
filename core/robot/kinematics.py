"""Batched forward kinematics of a URDF arm, and the bound on how far a point of a link moves in a joint step.

Forward kinematics: a link's world frame is mount @ (origin_j @ motion_j(q_j) along the joints from the root),
with motion_j a rotation by q_j about the unit axis (revolute, continuous), a translation by q_j along it
(prismatic) or the identity (fixed); numpy over n configurations at once.

The motion bound (docs/geometry.md). On a straight joint-space step q(t) = q + t dq, t in [0, 1], a point x fixed
in link L has velocity dx/dt = sum_j dq_j v_j over the actuated joints j on L's chain, v_j = w_j x (x - o_j) for
a revolute joint (w_j its unit world axis, o_j its origin, on the axis) and v_j = a_j (unit) for a prismatic one.
|w_j x (x - o_j)| = dist(x, axis_j), so the path length int_0^1 |dx/dt| dt <= sum_j |dq_j| c_j(x) whenever
c_j(x) bounds dist(x, axis_j) in EVERY configuration (c_j = 1 for a prismatic joint). Write x in the child frame
of j, where axis j is the fixed line through the origin along a_j: x = e_1 + R_1 M_1(e_2 + R_2 M_2(... + y)),
with e_i the (fixed) position of the i-th actuated joint after j in the child frame of the one before (fixed
joints composed in), R_i fixed rotations, M_i the i-th joint's motion (a rotation, norm-preserving, or a shift by
q_i a_i, |q_i| <= max(|lower_i|, |upper_i|)) and y x's (fixed) position in the child frame of the last one.
Rotations keep norms and the projection P off a_j shortens vectors, so by the triangle inequality
dist(x, axis_j) = |P x| <= |P e_1| + |e_2| + ... + |y| + sum over prismatic i of max|q_i| (just |P y| when no
actuated joint follows j): configuration independent. Joints off L's chain do not move x (coefficient 0).
"""

from __future__ import annotations

import numpy as np

from .urdf import Arm, Joint, hull_points

__all__ = ["link_transforms", "motion_coefficients", "max_motion", "coefficient_max"]


def link_transforms(arm: Arm, q: np.ndarray) -> dict[str, np.ndarray]:
    """(n, D) configurations (radians, metres) -> {link: (n, 4, 4) its frame in the world}, for every link."""
    q = _configurations(arm, q)
    n = len(q)
    out = {arm.base_link: np.repeat(arm.mount[None], n, axis=0)}
    for j in arm.tree:
        parent = out[j.parent]
        out[j.child] = parent @ j.origin if j.index < 0 else parent @ (j.origin @ _motion(j, q[:, j.index]))
    return out


def _configurations(arm: Arm, q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != arm.dof:
        raise ValueError(f"q must be (n, {arm.dof}) for the joints {arm.joints}, got shape {q.shape}")
    return q


def _motion(j: Joint, q: np.ndarray) -> np.ndarray:
    """(n,) joint values -> (n, 4, 4): rotation about (Rodrigues) or translation along the unit axis."""
    m = np.zeros((len(q), 4, 4))
    m[:] = np.eye(4)
    if j.kind == "prismatic":
        m[:, :3, 3] = q[:, None] * j.axis
        return m
    x, y, z = j.axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    m[:, :3, :3] += np.sin(q)[:, None, None] * k + (1.0 - np.cos(q))[:, None, None] * (k @ k)
    return m


def motion_coefficients(arm: Arm, link: str, points: np.ndarray) -> np.ndarray:
    """(k, 3) points, metres, in ``link``'s frame -> (k, D) coefficients, metres per radian (1 per prismatic
    metre): point i travels at most ``coeff[i] @ |dq|`` on any straight joint step dq (module docstring)."""
    parent_of = {j.child: j for j in arm.tree}
    if link != arm.base_link and link not in parent_of:
        raise ValueError(f"no link {link!r} in arm {arm.name!r}")
    v = np.asarray(points, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"points must be (k, 3), got shape {v.shape}")
    coeff = np.zeros((len(v), arm.dof))
    rest = np.zeros(len(v))  # the bound of the chain beyond the current vector v, metres
    cur = link
    while cur in parent_of:
        j = parent_of[cur]
        if j.index >= 0:  # v is in j's child frame, whose origin is on j's axis
            along = v @ j.axis
            off_axis = np.sqrt(np.maximum(np.einsum("ij,ij->i", v, v) - along**2, 0.0))
            coeff[:, j.index] = 1.0 if j.kind == "prismatic" else off_axis + rest
            rest = rest + np.linalg.norm(v, axis=1)
            if j.kind == "prismatic":
                rest = rest + max(abs(arm.lower[j.index]), abs(arm.upper[j.index]))
            v = np.broadcast_to(np.zeros(3), v.shape)  # from here on: j's origin (its motion applied first)
        v = v @ j.origin[:3, :3].T + j.origin[:3, 3]  # into the parent link's frame
        cur = j.parent
    return coeff


def max_motion(arm: Arm, link: str, points: np.ndarray, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """(k, 3) points in ``link``'s frame, steps (n, D) -> (n, D) -> (k, n) metres: a bound on each point's path
    length along each straight step."""
    dq = np.abs(_configurations(arm, qb) - _configurations(arm, qa))
    return motion_coefficients(arm, link, points) @ dq.T


def coefficient_max(arm: Arm) -> np.ndarray:
    """(D,) metres per joint unit: the largest coefficient over every collision shape of the arm.

    The coefficients are convex in the point (norms of affine maps plus constants), so over a shape each is
    largest at one of its :func:`~voxcegar.core.robot.urdf.hull_points`."""
    out = np.zeros(arm.dof)
    for link in arm.links:
        pts = np.concatenate([hull_points(s) for s in arm.shapes_of(link)])
        out = np.maximum(out, motion_coefficients(arm, link, pts).max(axis=0))
    return out
