"""The robot as the loop sees it: spheres whose centres follow a configuration, a motion bound, exact contact.

A configuration is a vector (D,): the gripper's position for a sphere robot (D = 3), joint values for an arm.
Between two consecutive poses the configuration moves on the straight line between them (Cartesian for the
gripper, joint space for an arm: what a joint trajectory controller does). The model checker sees only spheres
(``centres``, ``radii``); soundness between poses rests on ``step_bounds``: the longest path any point of a
sphere travels along a step (docs/geometry.md). UNSAFE rests on ``first_contact``: the robot's exact shape,
moving continuously, touching a SOLID Max-resolution voxel.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .contact import Contact, first_contact, segment_box_distance, solid_voxels_near


class Body:
    """What the loop needs of a robot (one implementation per kind of robot)."""

    #: (S,) metres, each sphere's radius (padding included)
    radii: np.ndarray
    #: (S,) what each sphere belongs to, for reports ("gripper", or a link name)
    owners: list[str]
    #: the kind of thing the report says touches ("sphere" or "link")
    part_kind: str = "sphere"
    #: (S,) after the last cover refinement, each sphere's id before it (-1: a new sphere); None: never refined
    sphere_origin: np.ndarray | None = None

    @property
    def n_spheres(self) -> int:
        return len(self.radii)

    def describe(self) -> str:
        """One phrase for the report's notes: what the spheres are."""
        return f"{self.n_spheres} sphere(s)"

    def centres(self, configs: np.ndarray, spheres: np.ndarray | None = None) -> np.ndarray:
        """(n, D) configurations -> (S, n, 3) metres, the sphere centres in the world (only ``spheres`` (k,):
        (k, n, 3), each the same as in the whole)."""
        raise NotImplementedError

    def point(self, configs: np.ndarray) -> np.ndarray:
        """(n, D) -> (n, 3) metres: the point a report shows for a pose (the gripper, the tool flange)."""
        raise NotImplementedError

    def step_bounds(self, ca: np.ndarray, cb: np.ndarray) -> np.ndarray:
        """(n, D), (n, D) -> (S, n) metres: the longest path any point of each sphere travels along the
        straight step ca -> cb (an upper bound, valid for every part of the step in proportion)."""
        raise NotImplementedError

    def first_contact(self, run: np.ndarray, clearance: float, occupancy: np.ndarray, translate: np.ndarray,
                      voxel_size: float, steps: set[int] | None = None,
                      segments: list[str] | None = None) -> Contact | None:
        """The first exact contact of the run through configurations (k, D), or None (none proved).

        ``steps``: only these steps (k: the motion from run[k - 1] to run[k]; 0: the initial pose) can hold
        a contact (the caller knows the others are clear); None: all. ``segments``: each run pose's segment
        (what the robot carries on the step into it)."""
        raise NotImplementedError

    def present(self, segment_of: np.ndarray, names: list[str],
                successors: list[tuple[int, ...]]) -> np.ndarray | None:
        """(S, P) bool: where each sphere exists (a payload only where carried); None: everywhere."""
        del segment_of, names, successors
        return None

    def step_margin(self, ca: np.ndarray, cb: np.ndarray, clearance: float, occupancy: np.ndarray,
                    translate: np.ndarray, voxel_size: float, segment: str | None = None) -> tuple[float, tuple[int, int, int]]:
        """How far (metres) the robot moving ca -> cb stays beyond its reach (radius + clearance) from every
        SOLID voxel, as the motion refinement measures it (negative: a contact), and the nearest voxel."""
        raise NotImplementedError

    def copy(self) -> Body:
        """An independent copy for one run of the loop (a body whose spheres never change is its own)."""
        return self

    def refine_cover(self, config: np.ndarray, sphere: int, inflation: np.ndarray, clearance: float,
                     occupancy: np.ndarray, translate: np.ndarray, voxel_size: float,
                     motion_floor: float = 0.0) -> int:
        """A hit of ``sphere`` at ``config`` (``inflation`` (S,) metres per sphere there) that the cover makes
        rather than the motion (the exact shape stays farther than the inflation): split the cover spheres
        responsible; returns how many (0: not a cover hit, an exact cover, or one the motion's refinement
        settles more cheaply; ``motion_floor``: the inflation below which the motion is not cut). Sphere ids
        change."""
        del config, sphere, inflation, clearance, occupancy, translate, voxel_size, motion_floor  # an exact cover
        return 0

    def clear_at(self, pose: int, config: np.ndarray, sphere: int, inflation: np.ndarray, clearance: float,
                 occupancy: np.ndarray, translate: np.ndarray, voxel_size: float, motion_floor: float = 0.0) -> list[int]:
        """A hit of ``sphere`` at ``pose`` (``config``; ``inflation`` (S,) metres per sphere there) where the exact
        shape of its part, grown by the largest inflation of the part's spheres there (at least ``motion_floor``),
        is shown clear of every SOLID voxel: the part's spheres (ids) that may then touch nothing at this pose
        (it is recorded, so :meth:`present` keeps them and their successors absent there). [] when not shown
        (or exact spheres)."""
        del pose, config, sphere, inflation, clearance, occupancy, translate, voxel_size, motion_floor
        return []

    def exact_margin(self, config: np.ndarray, clearance: float, occupancy: np.ndarray, translate: np.ndarray,
                     voxel_size: float, horizon: float,
                     sphere: int | None = None) -> tuple[float, str, tuple[int, int, int]] | None:
        """Where the exact shape is at ``config`` when its spheres are not it: (margin beyond the clearance,
        metres, the part, the voxel) if the shape (only ``sphere``'s part, if given) is within ``horizon``
        metres beyond the clearance of a SOLID voxel; None for a body whose spheres are its exact shape (the
        gripper), or when nothing is that near."""
        del config, clearance, occupancy, translate, voxel_size, horizon, sphere
        return None

    def inflation(self, configs: np.ndarray, edges: Sequence[tuple[int, int]], n_poses: int,
                  spheres: np.ndarray | None = None) -> np.ndarray:
        """(S, P) metres: per sphere and pose, half its longest step bound into or out of the pose (only
        ``spheres`` (k,): (k, P), each row the same as in the whole).

        Every point of a step p -> q travels a path of length at most b (``step_bounds``); at any moment it is
        within b / 2 of where it is at p or at q, so the sphere inflated by b / 2 at both poses covers the
        step (docs/geometry.md)."""
        return pose_inflation(self.half_bounds(configs, edges, spheres), edges, n_poses)

    def half_bounds(self, configs: np.ndarray, edges: Sequence[tuple[int, int]],
                    spheres: np.ndarray | None = None) -> np.ndarray:
        """(S, E) metres: half of each sphere's motion bound along each edge (rows ``spheres`` only, if given)."""
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        if not len(e):
            return np.zeros((self.n_spheres if spheres is None else len(spheres), 0))
        half = 0.5 * self.step_bounds(configs[e[:, 0]], configs[e[:, 1]])           # (S, E)
        return half if spheres is None else half[np.asarray(spheres, dtype=np.int64)]


def pose_inflation(half: np.ndarray, edges: Sequence[tuple[int, int]], n_poses: int) -> np.ndarray:
    """(k, P) metres: per row of ``half`` (k, E) and pose, its largest value over the edges into or out of the pose."""
    h = np.zeros((len(half), n_poses))
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    for col in (0, 1) if len(e) else ():
        # per pose the max of its edges' columns: sorted by pose, one reduceat (a max is exact in any order)
        order = np.argsort(e[:, col], kind="stable")
        pose = e[order, col]
        start = np.flatnonzero(np.concatenate([[True], pose[1:] != pose[:-1]]))
        top = np.maximum.reduceat(half[:, order], start, axis=1)
        h[:, pose[start]] = np.maximum(h[:, pose[start]], top)
    return h


class SphereBody(Body):
    """The gripper of spheres: a configuration is the pose point (3,) metres; the spheres translate with it."""

    part_kind = "sphere"

    def __init__(self, spheres: Sequence[tuple[Sequence[float], float]]) -> None:
        self.offsets = np.asarray([o for o, _ in spheres], dtype=float).reshape(-1, 3)
        self.radii = np.asarray([r for _, r in spheres], dtype=float)
        self.owners = ["gripper"] * len(self.radii)

    @property
    def spheres(self) -> list[tuple[tuple[float, float, float], float]]:
        return [((float(o[0]), float(o[1]), float(o[2])), float(r))
                for o, r in zip(self.offsets, self.radii, strict=True)]

    def centres(self, configs: np.ndarray, spheres: np.ndarray | None = None) -> np.ndarray:
        c = np.asarray(configs, dtype=float).reshape(-1, 3)
        off = self.offsets if spheres is None else self.offsets[np.asarray(spheres, dtype=np.int64)]
        return c[None, :, :] + off[:, None, :]

    def point(self, configs: np.ndarray) -> np.ndarray:
        return np.asarray(configs, dtype=float).reshape(-1, 3)

    def step_bounds(self, ca: np.ndarray, cb: np.ndarray) -> np.ndarray:
        # a translation: every point moves exactly the step's length
        d = np.linalg.norm(np.asarray(cb, float).reshape(-1, 3) - np.asarray(ca, float).reshape(-1, 3), axis=1)
        return np.broadcast_to(d, (self.n_spheres, len(d))).copy()

    def first_contact(self, run: np.ndarray, clearance: float, occupancy: np.ndarray, translate: np.ndarray,
                      voxel_size: float, steps: set[int] | None = None,
                      segments: list[str] | None = None) -> Contact | None:
        del segments  # the gripper carries nothing
        return first_contact(run, self.spheres, clearance, occupancy, translate, voxel_size, steps)

    def step_margin(self, ca: np.ndarray, cb: np.ndarray, clearance: float, occupancy: np.ndarray,
                    translate: np.ndarray, voxel_size: float, segment: str | None = None) -> tuple[float, tuple[int, int, int]]:
        del segment
        # exact for spheres: each centre moves on the straight segment
        best, which = np.inf, (0, 0, 0)
        ca, cb = np.asarray(ca, float), np.asarray(cb, float)
        reach = 0.5 * float(np.linalg.norm(cb - ca))
        for off, r in zip(self.offsets, self.radii, strict=True):
            sa, sb = ca + off, cb + off
            far = r + clearance + reach + voxel_size
            vox = solid_voxels_near(occupancy, translate, voxel_size, np.minimum(sa, sb) - far,
                                    np.maximum(sa, sb) + far)
            if not len(vox):
                continue
            lo = translate + vox * voxel_size
            d, _ = segment_box_distance(sa, sb, lo, lo + voxel_size)
            k = int(np.argmin(d))
            if float(d[k]) - r - clearance < best:
                best, which = float(d[k]) - r - clearance, (int(vox[k][0]), int(vox[k][1]), int(vox[k][2]))
        return best, which
