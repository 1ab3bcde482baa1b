"""A URDF arm as the loop sees it: link covers of spheres following the joints, and exact link contact.

The model checker sees the arm as spheres (each link's collision shapes covered by spheres, padding added,
:mod:`.cover`) whose centres follow forward kinematics (:mod:`.kinematics`). Between two poses the joints move
on the straight joint-space line; a point of a sphere travels at most ``coeff @ |dq|`` (the chain bound of
:func:`.kinematics.motion_coefficients`, plus the sphere's radius on every revolute joint of its chain), so the
inflation of each sphere is half of its own bound (docs/geometry.md).

UNSAFE is confirmed on the arm as it is: along each step of a run, the first configuration at which a link's
exact collision shape (box, cylinder, sphere, mesh triangles), grown by the padding, comes within the clearance
of a SOLID Max-resolution voxel (:func:`.shapes.shape_box_witness`, a pair of points, one in the shape and one
in the voxel). The search bisects the step in joint space and discards a part only when every cover sphere
stays farther than its half motion bound from every SOLID voxel (a lower bound: the cover contains the shape).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..body import Body
from ..contact import (Contact, contact_reach, least_within, nearest_bounds, nearest_boxes, point_box_distance,
                       solid_voxels_near)
from .cells import cell_sphere, initial_cells, split
from .kinematics import link_transforms, motion_coefficients
from .shapes import separation_along, shape_box_witness
from .trajectory import count_joint_poses, sample_joint_path
from .urdf import Arm, Shape, hull_points

#: parts of a step narrower than this (metres of motion bound) are not bisected further by the contact search
CONTACT_RESOLUTION = 1e-7
#: cover refinement stops at this many spheres (a cover this fine means a near miss against a flat face)
MAX_SPHERES = 4000
#: how many configurations one step's exact contact search may visit
MAX_CONTACT_NODES = 512
#: clear_at's certificate needs the shape's lower-bounded margin above the inflation by this much (metres: far
#: above the rounding of coordinates, ~1e-15 m)
CLEAR_MARGIN = 1e-9
#: a cover hit goes to the motion when the hit sphere's excess (how far it reaches beyond the shape) is more than
#: this many times what it may be (exact margin - inflation): the cover would need more than log2 of it halvings
#: (a split multiplies the spheres there by 8, and each sphere is a row at every pose), where halving the steps
#: at the pose halves the inflation with a few poses
MOTION_FIRST = 4.0


def sat_separation(shape: Shape, T: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) metres: the largest separation along the 15 separating axes of the shape's oriented bounding box
    (placed by link frame ``T``) and each closed box [lo, hi] (N, 3); spheres: centre distance minus radius.
    Where positive it is a lower bound of the distance (a gap along any unit axis is at most the distance). For a
    box or a sphere shape, <= 0 means the shape meets the box: two boxes without a separating axis among these
    15 overlap (the separating axis theorem), a sphere whose centre is within its radius of the box meets it."""
    F = T @ shape.origin
    R, c = F[:3, :3], F[:3, 3]
    mid, half_b = 0.5 * (lo + hi), 0.5 * (hi - lo)
    if shape.kind == "sphere":
        return point_box_distance(c, lo, hi) - float(shape.size[0])
    if shape.kind == "box":
        half_a = 0.5 * np.asarray(shape.size, dtype=float)
    elif shape.kind == "cylinder":
        half_a = np.array([shape.size[0], shape.size[0], 0.5 * shape.size[1]], dtype=float)
    else:
        v = np.asarray(shape.vertices, dtype=float)
        vlo, vhi = v.min(axis=0), v.max(axis=0)
        c, half_a = c + R @ (0.5 * (vlo + vhi)), 0.5 * (vhi - vlo)
    axes = [R[:, i] for i in range(3)] + list(np.eye(3))
    axes += [np.cross(R[:, i], e) for i in range(3) for e in np.eye(3)]
    U = np.array([u / n for u in axes if (n := np.linalg.norm(u)) > 1e-9])          # (k, 3)
    r_a = np.abs(U @ R) @ half_a                                                    # (k,)
    r_b = half_b @ np.abs(U).T                                                      # (N, k)
    sep = np.abs((mid - c) @ U.T) - r_a[None, :] - r_b
    return sep.max(axis=1)


@dataclass
class Part:
    """What can touch: a link's collision shapes, or a payload carried on some segments (``segments``).

    cells : (shape index, lo (3,), hi (3,)) in that shape's frame, one cover sphere each (:mod:`.cells`)"""

    name: str
    link: str
    shapes: list[Shape]
    segments: frozenset[str] | None = None   # None: always there
    cells: list[tuple[int, np.ndarray, np.ndarray]] = field(default_factory=list)
    centres: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))   # (k, 3) link frame, set by the body
    radii: np.ndarray = field(default_factory=lambda: np.zeros(0))          # (k,) metres, padding included

    def cover(self, padding: float) -> tuple[np.ndarray, np.ndarray]:
        """(centres (k, 3) metres in the link frame, radii (k,) metres with ``padding``)."""
        cen, rad = [], []
        for i, lo, hi in self.cells:
            sh = self.shapes[i]
            c, r = cell_sphere(sh, lo, hi)
            cen.append(sh.origin[:3, :3] @ c + sh.origin[:3, 3])
            rad.append(r + padding)
        return np.asarray(cen, dtype=float).reshape(-1, 3), np.asarray(rad, dtype=float)


class ArmBody(Body):
    """An arm: a configuration is its joint values (D,)."""

    part_kind = "link"

    def __init__(self, arm: Arm, parts: list[Part], *, padding: float = 0.0, cover_radius: float = 0.08,
                 tool: str | None = None, given_spheres: bool = False) -> None:
        self.arm, self.parts, self.padding, self.cover_radius = arm, parts, float(padding), float(cover_radius)
        self.given_spheres = given_spheres
        self.tool = tool or ("tool0" if any(j.child == "tool0" for j in arm.tree) else arm.tree[-1].child)
        for p in parts:
            if not p.cells:
                p.cells = [(i, lo, hi) for i, sh in enumerate(p.shapes) for lo, hi in initial_cells(sh, cover_radius)]
        self.cover_refinements = 0
        self.cleared: dict[int, set[int]] = {}  # part -> poses where clear_at showed its shape clear
        self._index()

    def copy(self) -> ArmBody:
        """An independent copy (the loop refines the cover of its own)."""
        import copy
        out = copy.copy(self)
        out.cleared = {i: set(q) for i, q in self.cleared.items()}
        out.parts = [copy.copy(p) for p in self.parts]
        for p in out.parts:
            p.cells = list(p.cells)
        out._index()
        return out

    def refine_spheres(self, spheres: list[int]) -> int:
        """Split cover spheres into the spheres of their cells' halves (:func:`.cells.split`); returns how many
        were split (a sphere shape, or one already tiny, is not). Sphere ids change."""
        done = 0
        # per part, the old id of each of its spheres (-1: a new one), kept in step with its cells
        origin = [np.flatnonzero(self.sphere_part == i).tolist() for i in range(len(self.parts))]
        for s in sorted({int(x) for x in spheres}, reverse=True):  # last first: earlier ids stay valid
            pi = int(self.sphere_part[s])
            part = self.parts[pi]
            k = int(s - np.flatnonzero(self.sphere_part == pi)[0])
            i, lo, hi = part.cells[k]
            kids = split(part.shapes[i], lo, hi)
            if kids:
                part.cells[k:k + 1] = [(i, a, b) for a, b in kids]
                origin[pi][k:k + 1] = [-1] * len(kids)
                done += 1
        if done:
            self.cover_refinements += done
            self._index()
            self.sphere_origin = np.array([o for part in origin for o in part], dtype=np.int64)
        return done

    def refine_sphere(self, s: int) -> bool:
        """Split one cover sphere (see :meth:`refine_spheres`)."""
        return self.refine_spheres([s]) == 1

    def _index(self) -> None:
        # step_contact's results for this cover (the loop confirms the same steps again between refinements)
        self._contacts: dict[tuple, tuple[np.ndarray, tuple[float, dict] | None]] = {}
        for p in self.parts:
            p.centres, p.radii = p.cover(self.padding)
        self.sphere_part = np.concatenate([np.full(len(p.cells), i) for i, p in enumerate(self.parts)]).astype(int)
        self.local = np.concatenate([p.centres for p in self.parts]).reshape(-1, 3)
        self.radii = np.concatenate([p.radii for p in self.parts]).astype(float)
        self.owners = [self.parts[i].name for i in self.sphere_part]
        revolute = np.array([k != "prismatic" for k in self.arm.kinds])
        rows = []
        for p in self.parts:
            c = motion_coefficients(self.arm, p.link, p.centres)                  # (k, D)
            # every point of a sphere is within its radius of the centre: r more from each revolute axis it
            # turns about (joints on its chain have a positive coefficient)
            rows.append(c + np.where((c > 0) & revolute[None, :], p.radii[:, None], 0.0))
        self.coeff = np.concatenate(rows).reshape(-1, self.arm.dof)              # (S, D)
        # per part: the largest coefficient over its shapes (convex in the point: at a hull point), with the
        # padding as for a sphere's radius
        pc = []
        for p in self.parts:
            pts = np.concatenate([hull_points(sh) for sh in p.shapes])
            c = motion_coefficients(self.arm, p.link, pts).max(axis=0)
            pc.append(c + np.where((c > 0) & revolute, self.padding, 0.0))
        self.part_coeff = np.asarray(pc).reshape(-1, self.arm.dof)               # (P, D)

    def parts_on(self, segment: str | None) -> list[int]:
        """The parts present on a step into a pose of ``segment`` (None: every part)."""
        return [i for i, p in enumerate(self.parts)
                if segment is None or p.segments is None or segment in p.segments]

    def present(self, segment_of: np.ndarray, names: list[str], successors: list[tuple[int, ...]]) -> np.ndarray | None:
        """(S, P) bool: a payload's spheres exist at the poses of its segments and at every pose a step into
        them starts from (where it is picked up), and no part's spheres at the poses :meth:`clear_at` cleared it
        at; None when every sphere is everywhere."""
        if all(p.segments is None for p in self.parts) and not self.cleared:
            return None
        seg = np.asarray(segment_of)
        out = np.ones((self.n_spheres, len(seg)), dtype=bool)
        for i, p in enumerate(self.parts):
            if p.segments is None:
                continue
            carry = np.isin(seg, [names.index(n) for n in p.segments])
            starts = np.array([any(carry[q] for q in succ) for succ in successors], dtype=bool)
            out[self.sphere_part == i] = carry | starts
        for i, poses in self.cleared.items():
            out[np.ix_(self.sphere_part == i, sorted(poses))] = False
        return out

    def clear_at(self, pose: int, config: np.ndarray, sphere: int, inflation: np.ndarray, clearance: float,
                 occupancy: np.ndarray, translate: np.ndarray, voxel_size: float, motion_floor: float = 0.0) -> list[int]:
        # each point of the part lies in one of its spheres, whose inflation bounds that point's half-step
        # motion around the pose: the shape grown by the largest of them covers the part there (docs/geometry.md)
        part = int(self.sphere_part[sphere])
        mine = np.flatnonzero(self.sphere_part == part)
        h = np.asarray(inflation, dtype=float)[mine]
        if not np.any(h >= 0):
            return []
        # a shape itself closer than the motion tolerance is a graze the loop does not settle (it goes aside)
        top = max(float(h.max()), float(motion_floor))
        # a rigorous lower bound of the shape's margin (cover, separating axes, the gap along the witnesses)
        found = self.exact_at(config, clearance, occupancy, translate, voxel_size, parts=[part],
                              horizon=2.0 * top + voxel_size, exact_within=2.0 * top + voxel_size)[0]
        if not found["lower"] > top + CLEAR_MARGIN:
            return []
        self.cleared.setdefault(part, set()).add(int(pose))
        return [int(s) for s in mine[h >= 0]]

    def describe(self) -> str:
        links = len({p.link for p in self.parts if p.segments is None})
        how = ("given spheres" if self.given_spheres
               else f"a cover of spheres (radius at most {self.cover_radius:g} m before refinement)")
        pad = f", padding {self.padding:g} m" if self.padding else ""
        return f"arm {self.arm.name!r}: {links} link(s) as {how}, {self.n_spheres} spheres{pad}"

    def refine_cover(self, config: np.ndarray, sphere: int, inflation: np.ndarray, clearance: float,
                     occupancy: np.ndarray, translate: np.ndarray, voxel_size: float,
                     motion_floor: float = 0.0) -> int:
        part = int(self.sphere_part[sphere])
        h = np.asarray(inflation, dtype=float)
        # witnessed up to the inflation (a lower bound would not show that the shape comes within it)
        exact = self.exact_at(config, clearance, occupancy, translate, voxel_size, parts=[part],
                              horizon=float(h.max()), exact_within=float(h.max()))[0]["margin"]
        if exact <= h[sphere]:
            return 0  # the shape itself comes within the inflation: the motion is to blame
        gaps, _ = self._sphere_gaps(self.centres(config)[:, 0, :], h + clearance + voxel_size, occupancy,
                                    translate, voxel_size)
        # the hit sphere reaches `excess` beyond the shape towards the SOLID voxels; the hit goes once its excess
        # is below exact - h: a split about halves it, so many halvings are needed when that is much smaller
        excess = exact - (float(gaps[sphere]) - clearance)
        if excess > MOTION_FIRST * (exact - h[sphere]) and h[sphere] > 2.0 * motion_floor:
            return 0  # halving the steps here (halving h) is cheaper than the cover's many splits
        # every sphere of the part whose inflated cover touches here, last first (ids after a split shift)
        mine = np.flatnonzero((gaps - clearance <= h + 1e-12) & (self.sphere_part == part))
        if self.n_spheres + len(mine) > MAX_SPHERES:
            return 0  # the loop goes on with the motion, and ends UNKNOWN if that cannot settle it either
        return self.refine_spheres(mine.tolist())

    # ------------------------------------------------------------ kinematics

    def _frames(self, configs: np.ndarray) -> dict[str, np.ndarray]:
        return link_transforms(self.arm, np.asarray(configs, dtype=float).reshape(-1, self.arm.dof))

    def centres(self, configs: np.ndarray, spheres: np.ndarray | None = None) -> np.ndarray:
        frames = self._frames(configs)
        if spheres is None:
            out = []
            for p in self.parts:
                T = frames[p.link]                                               # (n, 4, 4)
                out.append(np.einsum("nij,kj->kni", T[:, :3, :3], p.centres) + T[None, :, :3, 3])
            return np.concatenate(out, axis=0)
        sel = np.asarray(spheres, dtype=np.int64)
        res = np.empty((len(sel), len(next(iter(frames.values()))), 3))
        for i, p in enumerate(self.parts):  # the same arithmetic per sphere as above
            mine = np.flatnonzero(self.sphere_part[sel] == i)
            if len(mine):
                T = frames[p.link]
                res[mine] = np.einsum("nij,kj->kni", T[:, :3, :3], self.local[sel[mine]]) + T[None, :, :3, 3]
        return res

    def point(self, configs: np.ndarray) -> np.ndarray:
        return self._frames(configs)[self.tool][:, :3, 3]

    def step_bounds(self, ca: np.ndarray, cb: np.ndarray) -> np.ndarray:
        dq = np.abs(np.asarray(cb, float).reshape(-1, self.arm.dof) - np.asarray(ca, float).reshape(-1, self.arm.dof))
        # summed joint by joint, not by BLAS (whose rounding follows the matrix's shape): a sphere's bound is the
        # same number however many spheres there are, so rows kept across a cover refinement stay exact
        out = self.coeff[:, :1] * dq[None, :, 0]
        for j in range(1, self.arm.dof):
            out += self.coeff[:, j:j + 1] * dq[None, :, j]
        return out

    def sampling(self, step: float) -> dict:
        """build_pose_graph's keywords: joint-space sampling so that no sphere point moves more than ``step``."""
        cmax = self.coeff.max(axis=0)
        return {"sample": lambda w: sample_joint_path(w, cmax, step),
                "count": lambda w: count_joint_poses(w, cmax, step), "point": self.point}

    # ------------------------------------------------------------ distances

    def _sphere_gaps(self, centres: np.ndarray, far: np.ndarray, occ: np.ndarray, translate: np.ndarray,
                     vs: float, parts: list[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """centres (S, 3) -> per sphere: (least distance from its surface to a SOLID voxel within ``far`` (S,)
        metres of it, inf if none; that voxel (S, 3)). One window of voxels per part."""
        gaps = np.full(self.n_spheres, np.inf)
        which = np.zeros((self.n_spheres, 3), dtype=np.int64)
        for i in range(len(self.parts)) if parts is None else parts:
            sel = np.flatnonzero(self.sphere_part == i)
            if not len(sel):
                continue
            c, r = centres[sel], self.radii[sel]
            pad = (r + far[sel])[:, None]
            vox = solid_voxels_near(occ, translate, vs, (c - pad).min(axis=0), (c + pad).max(axis=0))
            if not len(vox):
                continue
            # each sphere's nearest voxel of the window, measured only near it (not spheres x voxels)
            d, k = nearest_boxes(c, translate + vox * vs, vs)
            gaps[sel] = d - r
            which[sel] = vox[k]
        return gaps, which

    def step_margin(self, ca: np.ndarray, cb: np.ndarray, clearance: float, occupancy: np.ndarray,
                    translate: np.ndarray, voxel_size: float, segment: str | None = None) -> tuple[float, tuple[int, int, int]]:
        # a lower bound for the cover: every configuration of the step is within half the bound of an end
        from scipy.spatial import cKDTree
        half = 0.5 * self.step_bounds(ca, cb)[:, 0]
        far = half + clearance + voxel_size
        S = self.n_spheres
        wins, lower, upper = [], np.full((2, S), np.inf), np.full((2, S), np.inf)
        for e, c in enumerate((ca, cb)):  # per end and part the voxel window of _sphere_gaps, and cheap bounds
            cen = self.centres(c)[:, 0, :]
            for i in self.parts_on(segment):
                sel = np.flatnonzero(self.sphere_part == i)
                if not len(sel):
                    continue
                pad = (self.radii[sel] + far[sel])[:, None]
                vox = solid_voxels_near(occupancy, translate, voxel_size, (cen[sel] - pad).min(axis=0),
                                        (cen[sel] + pad).max(axis=0))
                if len(vox):
                    lo = translate + vox * voxel_size
                    tree = cKDTree(lo + 0.5 * voxel_size)
                    lower[e, sel], upper[e, sel] = nearest_bounds(cen[sel], lo, voxel_size, tree)
                    wins.append((e, sel, cen[sel], vox, lo, tree))
        # only the least margin counts: spheres whose lower bound is above some sphere's true value are not it
        r = self.radii
        best = float((upper.min(axis=0) - r - half - clearance).min())
        cand = lower.min(axis=0) - r - half - clearance <= best + 1e-9 * (1.0 + abs(best))
        gap_e, which_e = np.full((2, S), np.inf), np.zeros((2, S, 3), dtype=np.int64)
        for e, sel, cen, vox, lo, tree in wins:  # those exactly, as _sphere_gaps measures them
            m = cand[sel]
            if m.any():
                d, k = nearest_boxes(cen[m], lo, voxel_size, tree)
                gap_e[e, sel[m]] = d - r[sel[m]]
                which_e[e, sel[m]] = vox[k]
        gaps = np.minimum(gap_e[0], gap_e[1]) - half - clearance
        s = int(np.argmin(gaps))
        v = which_e[0][s] if gap_e[0][s] <= gap_e[1][s] else which_e[1][s]
        return float(gaps[s]), (int(v[0]), int(v[1]), int(v[2]))

    def _part_gaps(self, centres: np.ndarray, horizon: np.ndarray, clearance: float, occ: np.ndarray,
                   translate: np.ndarray, vs: float, parts: list[int] | None = None,
                   windows: dict[int, tuple] | None = None) -> np.ndarray:
        """(P,) metres: a lower bound of each part's margin (distance of the padded shape beyond the clearance
        from every SOLID voxel) from its cover at ``centres`` (S, 3), looking ``horizon`` (P,) metres out: the
        least over its spheres of (distance to a SOLID voxel - radius - clearance) where that is at most the
        horizon (+1e-12), else a larger value or inf (the caller asks only which parts come that near)."""
        gaps = np.full(self.n_spheres, np.inf)
        for i in range(len(self.parts)) if parts is None else parts:
            sel = np.flatnonzero(self.sphere_part == i)
            if not len(sel):
                continue
            c, r = centres[sel], self.radii[sel]
            reach = r + (clearance + float(horizon[i]) + 1e-12)
            if windows is not None:  # the step's window holds every voxel this one would
                vox, lo, tree = windows[i]
            else:
                pad = (reach + 1e-9 * (1.0 + reach))[:, None]
                vox = solid_voxels_near(occ, translate, vs, (c - pad).min(axis=0), (c + pad).max(axis=0))
                lo, tree = translate + vox * vs, None
            if len(vox):
                gaps[sel] = least_within(c, reach, lo, vs, r, tree=tree)
        out = np.full(len(self.parts), np.inf)
        np.minimum.at(out, self.sphere_part, gaps - clearance)
        return out

    def exact_at(self, config: np.ndarray, clearance: float, occupancy: np.ndarray, translate: np.ndarray,
                 voxel_size: float, parts: list[int] | None = None, horizon: float = 0.0,
                 windows: dict[int, tuple] | None = None, exact_within: float = 0.0) -> list[dict]:
        """The margins of ``parts`` (default all) at one configuration: per part {part, margin, voxel, point},
        margin = the witness distance from the padded shape minus the clearance (<= 0: contact up to
        FLOAT_TOL) wherever that is at most ``exact_within`` metres; a larger margin may be a lower bound of it
        (from the cover and the separating axes; ``point`` None), which is all the contact search needs;
        ``lower`` is a rigorous lower bound of the margin (also along the convex witnesses' directions). Only
        SOLID voxels within ``horizon`` metres beyond the clearance of its cover are looked at (none: margin
        inf). ``windows``: per part (voxels, their corners, k-d tree) holding every voxel the part's own window
        would (:meth:`_step_windows`; the same result: voxels farther are never kept)."""
        frames = self._frames(config)
        reach = self.padding + clearance
        out = []
        for i in range(len(self.parts)) if parts is None else parts:
            p = self.parts[i]
            T = frames[p.link][0]
            cw = p.centres @ T[:3, :3].T + T[:3, 3]
            if windows is not None:
                vox, lo, tree = windows[i]
            else:
                pad = p.radii + clearance + horizon
                lo_w, hi_w = (cw - pad[:, None]).min(axis=0), (cw + pad[:, None]).max(axis=0)
                vox = solid_voxels_near(occupancy, translate, voxel_size, lo_w, hi_w)
                lo, tree = translate + vox * voxel_size, None
            # lower: a bound below the part's true margin (voxels beyond the horizon are farther than it)
            best: dict[str, Any] = {"part": i, "margin": np.inf, "voxel": None, "point": None, "lower": horizon}
            if len(vox):
                # a lower bound per voxel from the cover (it contains the padded shape); only voxels some
                # sphere comes near, nearest first, in batches until the bound passes the best witness
                # (measured only where a voxel may be kept: the same numbers as over every sphere and voxel)
                lb_cover = least_within(cw, p.radii + (reach + horizon - self.padding), lo, voxel_size, p.radii,
                                        per_box=True, tree=tree) + self.padding    # of the bare shapes
                keep = np.flatnonzero(lb_cover <= reach + horizon)
                for shape in p.shapes if len(keep) else []:
                    # per shape a sharper lower bound (its bounding box); a witness only where it may touch
                    sep = sat_separation(shape, T, lo[keep], lo[keep] + voxel_size)
                    lb = np.maximum(lb_cover[keep], np.maximum(0.0, sep))    # the separation, where positive
                    m_lb = float(lb.min()) - reach
                    if m_lb < best["margin"] and m_lb > exact_within:
                        k = int(np.argmin(lb))
                        v = vox[keep[k]]
                        best.update(margin=m_lb, voxel=(int(v[0]), int(v[1]), int(v[2])), point=None,
                                    distance=float(lb[k]) - self.padding)
                    rank = np.argsort(lb, kind="stable")
                    order, lb_sorted, sep_sorted = keep[rank], lb[rank], sep[rank]
                    for a in range(0, len(order), 64):
                        sel = order[a:a + 64]
                        if lb_sorted[a] > reach + exact_within:  # the rest: their lower bounds give their margin
                            best["lower"] = min(best["lower"], float(lb_sorted[a]) - reach)
                            if lb_sorted[a] - reach < best["margin"]:
                                v = vox[order[a]]
                                best.update(margin=float(lb_sorted[a]) - reach, point=None,
                                            voxel=(int(v[0]), int(v[1]), int(v[2])),
                                            distance=float(lb_sorted[a]) - self.padding)
                            break
                        dist, ps, pb = shape_box_witness(shape, T, lo[sel], lo[sel] + voxel_size)
                        rigid = lb_sorted[a:a + 64]
                        if shape.kind != "mesh":  # convex: the gap along the witness direction bounds it too
                            u = (pb - ps) / np.maximum(dist, 1e-300)[:, None]
                            along = separation_along(shape, T, lo[sel], lo[sel] + voxel_size, u)
                            rigid = np.maximum(rigid, np.where(dist > 0, along, -np.inf))
                        best["lower"] = min(best["lower"], float(rigid.min()) - reach)
                        if shape.kind in ("box", "sphere"):
                            # where they overlap, the projections converge slowly (~1e-11 m short of 0 as the
                            # overlap begins): the separating axes decide it exactly, so the first contact is
                            # not shown late
                            dist = np.where(sep_sorted[a:a + 64] <= 0.0, 0.0, dist)
                        k = int(np.argmin(dist))
                        m = float(dist[k]) - reach
                        if dist[k] <= contact_reach(reach):
                            m = min(m, 0.0)
                        v = vox[sel[k]]
                        if (m, tuple(v)) < (best["margin"], best["voxel"] or ()):  # ties: the lowest voxel index
                            best.update(margin=m, voxel=(int(v[0]), int(v[1]), int(v[2])),
                                        point=0.5 * (ps[k] + pb[k]), distance=float(dist[k]) - self.padding)
            out.append(best)
        return out

    def exact_margin(self, config: np.ndarray, clearance: float, occupancy: np.ndarray, translate: np.ndarray,
                     voxel_size: float, horizon: float,
                     sphere: int | None = None) -> tuple[float, str, tuple[int, int, int]] | None:
        parts = None if sphere is None else [int(self.sphere_part[min(sphere, self.n_spheres - 1)])]
        found = self.exact_at(config, clearance, occupancy, translate, voxel_size, parts=parts, horizon=horizon,
                              exact_within=horizon)
        best = min(found, key=lambda f: f["margin"])
        if best["voxel"] is None or not np.isfinite(best["margin"]) or best["point"] is None:
            return None  # nothing within the horizon (a lower bound beyond it says no more)
        return float(best["margin"]), self.parts[best["part"]].name, best["voxel"]

    def _step_windows(self, ca: np.ndarray, cb: np.ndarray, horizon: float, clearance: float, occ: np.ndarray,
                      translate: np.ndarray, vs: float, parts: list[int]) -> dict[int, tuple]:
        """Per part, the SOLID voxels (voxels (n, 3), corners (n, 3) metres, k-d tree of their centres) that any
        of its spheres can come within ``horizon`` + clearance of anywhere on the step ca -> cb: each sphere's
        centre stays within its motion bound of where it is at ca. One window for the whole contact search."""
        from scipy.spatial import cKDTree
        cen = self.centres(ca)[:, 0, :]
        pad = self.radii + clearance + horizon + self.step_bounds(ca, cb)[:, 0]
        pad = pad + 1e-9 * (1.0 + pad)
        out: dict[int, tuple] = {}
        for i in parts:
            sel = np.flatnonzero(self.sphere_part == i)
            if not len(sel):
                continue
            c, d = cen[sel], pad[sel][:, None]
            vox = solid_voxels_near(occ, translate, vs, (c - d).min(axis=0), (c + d).max(axis=0))
            lo = translate + vox * vs
            out[i] = (vox, lo, cKDTree(lo + 0.5 * vs) if len(vox) else None)
        return out

    def step_contact(self, ca: np.ndarray, cb: np.ndarray, clearance: float, occupancy: np.ndarray,
                     translate: np.ndarray, voxel_size: float,
                     parts: list[int] | None = None) -> tuple[float, dict] | None:
        """The first exact contact along the joint-space step ca -> cb: (t, contact) or None.

        Conservative advancement: at t, each part's exact margin m_p (from the witness distance) and its
        motion bound b_p over the whole step (every point of the padded shape travels at most b_p dt over dt)
        allow t to advance by min_p m_p / b_p without a contact. Parts whose cover stays farther than their
        remaining motion are dropped. At most MAX_CONTACT_NODES evaluations (then None: not shown). The same
        step on the same cover and grid is searched once (a pure function of them)."""
        ca, cb = np.asarray(ca, float), np.asarray(cb, float)
        key = (ca.tobytes(), cb.tobytes(), float(clearance), id(occupancy), np.asarray(translate, float).tobytes(),
               float(voxel_size), None if parts is None else tuple(parts))
        kept = self._contacts.get(key)
        if kept is None or kept[0] is not occupancy:
            kept = (occupancy, self._step_contact(ca, cb, clearance, occupancy, translate, voxel_size, parts))
            self._contacts[key] = kept
        found = kept[1]
        if found is None:
            return None
        hit = dict(found[1])
        hit["point"] = None if hit["point"] is None else np.array(hit["point"])  # the caller's own
        return found[0], hit

    def _step_contact(self, ca: np.ndarray, cb: np.ndarray, clearance: float, occupancy: np.ndarray,
                      translate: np.ndarray, voxel_size: float, parts: list[int] | None) -> tuple[float, dict] | None:
        dq = np.abs(cb - ca)
        bound = self.part_coeff @ dq                                              # (P,)
        args = (clearance, occupancy, translate, voxel_size)
        active = list(range(len(self.parts))) if parts is None else list(parts)
        windows = self._step_windows(ca, cb, float(bound[active].max()) if active else 0.0, *args, parts=active)
        t = 0.0
        for _ in range(MAX_CONTACT_NODES):
            c = ca + t * (cb - ca)
            horizon = bound * (1.0 - t)
            lower = self._part_gaps(self.centres(c)[:, 0, :], horizon, *args, parts=active, windows=windows)
            active = [i for i in active if lower[i] <= horizon[i] + 1e-12]
            if not active:
                return None
            found = self.exact_at(c, *args, parts=active, horizon=float(horizon[active].max()), windows=windows)
            hit = min(found, key=lambda f: f["margin"])
            if hit["margin"] <= 0.0:
                return t, hit
            # the witness distance is the true one up to its convergence (~1e-9 m): keep that much back
            dt = min((f["margin"] - 1e-9) / bound[f["part"]] if bound[f["part"]] > 0 else np.inf for f in found)
            # within that convergence of a contact the margin stalls at ~1e-9 m and dt at ~0: step on by the
            # resolution (no point moves more than CONTACT_RESOLUTION metres), so a contact is found to it
            dt = max(dt, CONTACT_RESOLUTION / max(float(bound.max()), 1e-300))
            if t >= 1.0:
                return None
            t = min(1.0, t + dt)  # free up to the end: the end itself is looked at once
        return None

    def first_contact(self, run: np.ndarray, clearance: float, occupancy: np.ndarray, translate: np.ndarray,
                      voxel_size: float, steps: set[int] | None = None,
                      segments: list[str] | None = None) -> Contact | None:
        run = np.asarray(run, dtype=float).reshape(-1, self.arm.dof)
        for k in range(len(run)):
            if steps is not None and k not in steps:
                continue
            a = run[k - 1] if k > 0 else run[0]
            # a payload is there on a step into a pose of its segments (it is carried along that step)
            parts = self.parts_on(None if segments is None else segments[k])
            found = self.step_contact(a, run[k], clearance, occupancy, translate, voxel_size, parts)
            if found is None:
                continue
            t, hit = found
            part = self.parts[hit["part"]]
            return Contact(step=k, fraction=t if k > 0 else 0.0, position=np.asarray(hit["point"]),
                           voxel=hit["voxel"], distance=float(hit["distance"]),
                           penetration=max(0.0, clearance - float(hit["distance"])), sphere=-1,
                           part=part.name, config=a + t * (run[k] - a))
        return None
