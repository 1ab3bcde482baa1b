"""Which Max-res voxels each robot sphere may touch at each pose, soundly for the motion.

Soundness between poses: every point of the straight motion between two consecutive poses
is within half their distance of one of them. Each pose ``p`` therefore gets its own
inflation ``h_p``, half the longest step into or out of it (``PoseGraph.inflation``), and
a sphere of radius ``radius + clearance + h_p`` at every pose covers the whole swept volume
(with the clearance). The test is done in integers so that every backend computes exactly
the same thing from the model. A row is one (sphere, pose):

* the sphere centre in voxel units is split into its voxel ``c`` and a sub-voxel cell ``f`` in
  ``0..Q-1`` (Q sub-cells per voxel edge);
* for a probe offset ``o`` (voxel ``c + o``), the per-axis gap in 1/Q voxel units between the
  sub-cell and the voxel is ``max(0, o*Q - (f+1), f - (o+1)*Q)``, a lower bound of the true gap;
* the voxel is touched when the sum of squared gaps is at most the row's threshold
  ``floor((rho * Q)^2)``, ``rho`` the inflated radius in voxels.

This never misses a voxel the inflated sphere meets, and may add voxels up to ``sqrt(3) / Q``
voxel edges beyond it. Where that looseness matters (a row whose loose test touches a voxel
that is SOLID in the Max grid and that the inflated sphere does not meet), the row is made
*exact*: for each (ox, oy) it lists the interval of oz whose voxel the inflated sphere meets,
computed from the float centre with a relative slack of ``EXACT_SLACK`` (the inclusive side).
So a SOLID Max voxel is touched at a pose iff it is within the inflated radius, up to that slack.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from collections.abc import Callable, Sequence

import numpy as np

from .errors import InputError

SUBCELLS = 8  # Q
#: relative slack of the exact rows, on the inclusive side (float rounding of the centre)
EXACT_SLACK = 1e-9
#: the probe box (2R+1)^3 above this is refused: it would not fit a checker (see issue 9)
MAX_PROBES = 2**21

Spheres = Sequence[tuple[Sequence[float], float]]
_SERIALS = itertools.count()


class StencilError(InputError):
    """The probe geometry cannot be built within the limits (the sphere spans too many voxels)."""


def _rho_threshold(rho: np.ndarray, q: int) -> np.ndarray:
    # a hair of slack so that float rounding can only make the test more inclusive; an absent sphere (rho < 0,
    # a payload not carried at that pose) touches nothing
    return np.where(rho < 0, -1, np.floor((np.maximum(rho, 0) * q) ** 2 * (1 + 1e-12) + 1e-9)).astype(np.int64)


def _probe_reach(rho_max: float, voxel_size: float) -> int:
    """R, the probe offsets' range, for the largest inflated radius ``rho_max`` (voxels); refused past MAX_PROBES."""
    reach = int(np.ceil(rho_max)) + 1
    probes = (2 * reach + 1) ** 3
    if probes > MAX_PROBES:
        raise StencilError(f"a sphere of inflated radius {rho_max * voxel_size:.4g} m spans {2 * reach + 1} "
                           f"Max-res voxels of {voxel_size:.4g} m per axis ({probes} probes per pose, over "
                           f"the limit of {MAX_PROBES}); use a lower Max-resolution or smaller spheres")
    return reach


def _gap2(reach: int, q: int) -> np.ndarray:
    """((2R+1) * Q,) int: the squared per-axis gap by (offset + R) * Q + sub-cell."""
    o = np.arange(-reach, reach + 1)[:, None]
    f = np.arange(q)[None, :]
    gap = np.maximum(0, np.maximum(o * q - (f + 1), f - (o + 1) * q))
    return (gap ** 2).ravel().astype(np.int64)


def _pose_rows(cen: np.ndarray, radii: np.ndarray, infl: np.ndarray, present: np.ndarray | None,
               st: Stencil) -> tuple[np.ndarray, np.ndarray]:
    """The rows of spheres (k,) radii at centres (k, n, 3) metres with inflation (k, n) metres, for ``st``'s grid:
    (centre (k, n, 3) voxel units, rho (k, n))."""
    c = (cen - st.translate) / st.voxel_size
    rho = (radii[:, None] + st.clearance + infl) / st.voxel_size
    if present is not None:
        rho = np.where(present, rho, -1.0)
    return c, rho


def _centre_voxel(c: np.ndarray, reach: int, max_res: int) -> np.ndarray:
    """Each centre's voxel (voxel units -> int), clamped to -(R+1)..M+R."""
    return np.clip(np.floor(c).astype(np.int64), -(reach + 1), max_res + reach)


def _subcell(c: np.ndarray, q: int) -> np.ndarray:
    """Each centre's sub-voxel cell in 0..Q-1 per axis, of its unclamped voxel."""
    return np.clip(np.floor((c - np.floor(c)) * q).astype(np.int64), 0, q - 1)


def exact_limit(rho: np.ndarray) -> np.ndarray:
    """The exact rows' bound on the squared centre-to-voxel distance (voxel units), -1 for absent spheres."""
    rho = np.asarray(rho, dtype=float)
    return np.where(rho < 0, -1.0, rho ** 2 * (1 + EXACT_SLACK) + EXACT_SLACK)


def nonzero_2d(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero`` of an (n, L) bool array, the same (row, column) int64 arrays in the same (row-major)
    order: from the flat indices, several times faster than numpy's 2-D nonzero."""
    flat = np.flatnonzero(mask)
    cols = mask.shape[1]
    if cols & (cols - 1) == 0 and cols:  # a power of 2: shift and mask
        shift = cols.bit_length() - 1
        return flat >> shift, flat & (cols - 1)
    row = flat // cols
    return row, flat - row * cols


def argwhere_3d(mask: np.ndarray) -> np.ndarray:
    """``np.argwhere`` of an (a, b, c) bool array: the same (k, 3) int64 indices in the same (row-major) order
    and memory layout (the transpose of a (3, k) array), from the flat indices: several times faster."""
    flat = np.flatnonzero(mask)
    b, c = mask.shape[1], mask.shape[2]
    out = np.empty((3, len(flat)), dtype=np.intp)
    np.floor_divide(flat, b * c, out=out[0])
    rest = flat - out[0] * (b * c)
    np.floor_divide(rest, c, out=out[1])
    np.subtract(rest, out[1] * c, out=out[2])
    return out.T


@dataclass
class Stencil:
    """The probe geometry shared by the model encoder, the loop and the refinement strategies.

    The robot is S spheres whose centres are given per pose (a gripper translating, or an arm's links); P poses.

    probe_reach  : R, probe offsets range over -R..R per axis (for every sphere)
    gap2         : ((2R+1) * Q,) int, squared gap by (offset + R) * Q + subcell
    rho          : (S, P) float, inflated radius per row in voxels (radius + clearance + inflation); -1 where
                   the sphere is absent (a payload on a pose that does not carry it)
    exact        : rows made exact: (sphere, pose) -> (zlo, zhi), each (2R+1, 2R+1) int by (ox+R, oy+R)

    The probe encodings' integer rows follow from ``centre`` and ``rho`` and are computed when first read
    (the per-row lists of the ``touched`` encoding never read them): ``centre_voxel``, ``subcell``,
    ``threshold`` (properties below).
    """

    centre: np.ndarray            # (S, P, 3) float, sphere centres in voxel units (unclamped)
    probe_reach: int
    gap2: np.ndarray
    rho: np.ndarray
    max_res: int
    radii: list[float]            # metres, as given
    offsets_m: list[tuple[float, float, float]]
    clearance: float
    voxel_size: float
    translate: np.ndarray
    q: int = SUBCELLS
    exact: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    #: the pose ids each add_poses / set_inflation touched, in order (what a cache of rows must look at again)
    edits: list[np.ndarray] = field(default_factory=list)
    #: made by :meth:`with_spheres`: (the serial of the stencil it came from, keep (S,) the old id of each
    #: sphere whose rows were copied or -1 for a new one, that stencil's len(edits) then); edits count anew
    derived: tuple[int, np.ndarray, int] | None = field(default=None, repr=False, compare=False)
    #: unique per object (a copy gets its own): what ``derived`` names, without keeping the old stencil alive
    serial: int = field(init=False, repr=False, compare=False, default_factory=lambda: next(_SERIALS))
    #: the probe rows computed so far: name -> (the centre and rho arrays and the reach they came from, the rows)
    _probe: dict[str, tuple[np.ndarray, np.ndarray, int, np.ndarray]] = field(init=False, repr=False, compare=False,
                                                                       default_factory=dict)

    @classmethod
    def build(cls, positions: np.ndarray, translate: np.ndarray, voxel_size: float, max_res: int,
              spheres: Spheres | float, inflation: np.ndarray | float, clearance: float = 0.0,
              q: int = SUBCELLS) -> Stencil:
        """A gripper of spheres translating with the pose: positions (P, 3) metres; translate (3,) metres;
        voxel_size metres (Max-res); spheres: [(offset (3,) metres, radius metres), ...], or one radius for a
        sphere at the pose; inflation: (P,) metres per pose (or one value for all), see
        ``PoseGraph.inflation``; clearance: metres kept from every SOLID voxel."""
        if isinstance(spheres, (int, float)):
            spheres = [((0.0, 0.0, 0.0), float(spheres))]
        pos = np.asarray(positions, dtype=float).reshape(-1, 3)
        offsets = np.asarray([o for o, _ in spheres], dtype=float).reshape(-1, 3)
        radii = np.array([float(r) for _, r in spheres])
        infl = np.broadcast_to(np.asarray(inflation, dtype=float), (len(pos),))
        st = cls.from_centres(pos[None, :, :] + offsets[:, None, :], radii,
                              np.broadcast_to(infl, (len(radii), len(pos))), translate, voxel_size, max_res,
                              clearance, q)
        st.offsets_m = [tuple(float(v) for v in off) for off in offsets]  # type: ignore[misc]
        return st

    @classmethod
    def from_centres(cls, centres: np.ndarray, radii: np.ndarray, inflation: np.ndarray, translate: np.ndarray,
                     voxel_size: float, max_res: int, clearance: float = 0.0, q: int = SUBCELLS,
                     present: np.ndarray | None = None) -> Stencil:
        """Spheres whose centres differ per pose (an arm): centres (S, P, 3) metres in the world; radii (S,)
        metres; inflation (S, P) metres per sphere and pose (``Body.inflation``); present (S, P) bool, where
        each sphere exists (None: everywhere)."""
        radii = np.asarray(radii, dtype=float).reshape(-1)
        cen = np.asarray(centres, dtype=float).reshape(len(radii), -1, 3)
        infl = np.broadcast_to(np.asarray(inflation, dtype=float), cen.shape[:2])
        rho = (radii[:, None] + clearance + infl) / voxel_size                                 # (S, P)
        reach = _probe_reach(float(rho.max()) if rho.size else 0.0, voxel_size)
        s = len(radii)
        st = cls(np.zeros((s, 0, 3)), reach, _gap2(reach, q), np.zeros((s, 0)), max_res,
                 [float(r) for r in radii], [(0.0, 0.0, 0.0)] * s,
                 float(clearance), float(voxel_size), np.asarray(translate, dtype=float), q)
        st.add_poses(cen, infl, present)
        return st

    def with_spheres(self, keep: np.ndarray, radii: np.ndarray, centres: np.ndarray, inflation: np.ndarray,
                     inflation_max: np.ndarray, present: np.ndarray | None = None) -> Stencil:
        """The stencil of a robot whose spheres changed (a cover refinement), as :meth:`from_centres` would
        build it, with only the new spheres' rows computed: sphere i is this stencil's sphere ``keep[i]`` (its
        rows copied) or, where keep[i] = -1, the next new sphere. radii (S,) metres, every sphere; for the k
        new ones: centres (k, P, 3) metres, inflation (k, P) metres, present (k, P) bool (None: everywhere);
        inflation_max (S,) metres, each sphere's largest inflation over every pose (the probe reach follows
        from it, as from_centres takes it). The copied rows are the old ones, exact rows not kept."""
        keep = np.asarray(keep, dtype=np.int64)
        radii = np.asarray(radii, dtype=float).reshape(-1)
        new = np.flatnonzero(keep < 0)
        # per sphere the largest rho over its poses: the rounding is monotone, so this is from_centres' max
        rho_top = (radii + self.clearance + np.asarray(inflation_max, dtype=float)) / self.voxel_size
        reach = _probe_reach(float(rho_top.max()) if len(rho_top) else 0.0, self.voxel_size)
        old = np.maximum(keep, 0)
        centre, rho = self.centre[old], self.rho[old]
        rows = _pose_rows(np.asarray(centres, dtype=float).reshape(len(new), -1, 3), radii[new],
                          np.broadcast_to(np.asarray(inflation, dtype=float), (len(new), self.n_poses)),
                          None if present is None else np.asarray(present, dtype=bool), self)
        for arr, part in zip((centre, rho), rows, strict=True):
            arr[new] = part
        st = Stencil(centre, reach, _gap2(reach, self.q), rho, self.max_res,
                     [float(r) for r in radii], [(0.0, 0.0, 0.0)] * len(radii), self.clearance, self.voxel_size,
                     self.translate, self.q)
        st.derived = (self.serial, keep, len(self.edits))
        return st

    # ------------------------------------------------------------ building and changing rows

    def _rows_inflation(self, inflation: np.ndarray, n: int) -> np.ndarray:
        """(n,) or (S, n) metres -> (S, n)."""
        return np.broadcast_to(np.asarray(inflation, dtype=float), (self.n_spheres, n))

    def add_poses(self, centres: np.ndarray, inflation: np.ndarray, present: np.ndarray | None = None) -> None:
        """Append poses: sphere centres (S, n, 3) metres in the world (or pose points (n, 3) for a gripper
        built with offsets) and their inflation (S, n) or (n,) metres; their ids follow the last."""
        cen = np.asarray(centres, dtype=float)
        if cen.ndim == 2:  # pose points of a translating gripper
            cen = cen[None, :, :] + np.asarray(self.offsets_m, dtype=float)[:, None, :]
        c, rho = _pose_rows(cen, np.asarray(self.radii), self._rows_inflation(inflation, cen.shape[1]), present, self)
        self.centre = np.concatenate([self.centre, c], axis=1)
        self.rho = np.concatenate([self.rho, rho], axis=1)
        self._probe.clear()
        self.edits.append(np.arange(self.n_poses - cen.shape[1], self.n_poses))

    def set_inflation(self, poses: np.ndarray, inflation: np.ndarray) -> None:
        """New inflation, (n,) or (S, n) metres, for existing poses; it may only shrink (the reach stays)."""
        poses = np.asarray(poses, dtype=np.int64)
        infl = self._rows_inflation(inflation, len(poses))
        rho = (np.asarray(self.radii)[:, None] + self.clearance + infl) / self.voxel_size
        rho = np.where(self.rho[:, poses] < 0, -1.0, rho)  # an absent sphere stays absent
        self.rho[:, poses] = rho
        self._probe.pop("threshold", None)  # rho changed in place
        self.edits.append(poses.copy())
        for s in range(self.n_spheres):
            for p in poses.tolist():
                if (s, p) in self.exact:
                    self.make_exact([(s, p)])

    def drop_rows(self, spheres: Sequence[int], pose: int) -> None:
        """The spheres touch nothing at ``pose`` from now on (absent there, as a payload not carried)."""
        s = np.asarray(spheres, dtype=np.int64)
        self.rho[s, pose] = -1.0
        self._probe.pop("threshold", None)  # rho changed in place
        for k in s.tolist():
            self.exact.pop((k, int(pose)), None)
        self.edits.append(np.array([pose], dtype=np.int64))

    def make_exact(self, rows: Sequence[tuple[int, int]]) -> None:
        """Make rows (sphere, pose) exact: touched iff the inflated sphere meets the voxel (+ slack)."""
        r = self.probe_reach
        o = np.arange(-r, r + 1)
        for s, p in rows:
            x = self.centre[s, p]
            lo = self.centre_voxel[s, p][:, None] + o[None, :]                 # (3, 2R+1) voxel index
            g = np.maximum(0.0, np.maximum(lo - x[:, None], x[:, None] - (lo + 1)))
            g2 = g * g
            lim = float(exact_limit(self.rho[s, p]))
            ok = (g2[0][:, None, None] + g2[1][None, :, None] + g2[2][None, None, :]) <= lim  # (ox, oy, oz)
            anyz = ok.any(axis=2)
            zlo = np.where(anyz, np.argmax(ok, axis=2) - r, r + 1)
            zhi = np.where(anyz, 2 * r - np.argmax(ok[:, :, ::-1], axis=2) - r, -r - 1)
            self.exact[(int(s), int(p))] = (zlo.astype(np.int64), zhi.astype(np.int64))

    def copy(self) -> Stencil:
        """An independent copy (the loop refines the motion on its own copy)."""
        import dataclasses
        return dataclasses.replace(self, centre=self.centre.copy(), rho=self.rho.copy(), exact=dict(self.exact),
                                   edits=list(self.edits), derived=None)

    # ------------------------------------------------------------ queries

    @property
    def n_poses(self) -> int:
        return self.centre.shape[1]

    @property
    def n_spheres(self) -> int:
        return self.centre.shape[0]

    @property
    def centre_voxel(self) -> np.ndarray:
        """(S, P, 3) int, Max-res voxel of each sphere centre, clamped to -(R+1)..M+R (a centre farther out
        touches no voxel of the grid either way)."""
        return self._probe_rows("centre_voxel", lambda: _centre_voxel(self.centre, self.probe_reach, self.max_res))

    @property
    def subcell(self) -> np.ndarray:
        """(S, P, 3) int in 0..Q-1: each centre's sub-voxel cell."""
        return self._probe_rows("subcell", lambda: _subcell(self.centre, self.q))

    @property
    def threshold(self) -> np.ndarray:
        """(S, P) int, the largest allowed sum of squared gaps per row."""
        return self._probe_rows("threshold", lambda: _rho_threshold(self.rho, self.q))

    def _probe_rows(self, name: str, make: Callable[[], np.ndarray]) -> np.ndarray:
        """The probe rows ``name``, made from the current centre and rho arrays (again when either was replaced;
        the methods that change them in place drop what they change)."""
        kept = self._probe.get(name)
        if kept is None or kept[0] is not self.centre or kept[1] is not self.rho or kept[2] != self.probe_reach:
            kept = (self.centre, self.rho, self.probe_reach, make())
            self._probe[name] = kept
        return kept[3]

    def offsets(self) -> np.ndarray:
        """(K, 3) int: every probe offset -R..R per axis (K = (2R+1)^3), x slowest."""
        r = np.arange(-self.probe_reach, self.probe_reach + 1)
        return np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)

    def chunk_poses(self, budget_bytes: int = 256 * 2**20) -> int:
        """How many poses one vectorised pass may take: about 40 bytes per (pose, probe)."""
        return max(1, int(budget_bytes // (40 * (2 * self.probe_reach + 1) ** 3)))

    def touched(self, pose: int) -> np.ndarray:
        """(n, 3) int: the Max-res voxels (inside the grid) the robot may touch at ``pose``, unique."""
        return _unique_rows(self.touched_many(np.array([pose]))[1], self.max_res)

    def touched_many(self, poses: np.ndarray, sphere: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """For poses (n,): (pose id per touched voxel (m,), Max-res voxel (m, 3)), inside the grid only.

        All spheres (voxels touched by two spheres appear twice), or only ``sphere``."""
        out_p, out_v = [], []
        for s in range(self.n_spheres) if sphere is None else [sphere]:
            p, v, _ = self._touched_rows(s, np.asarray(poses, dtype=np.int64))
            out_p.append(p)
            out_v.append(v)
        return np.concatenate(out_p), np.concatenate(out_v)

    def _touched_rows(self, s: int, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        off = self.offsets()
        r, q = self.probe_reach, self.q
        base = (off + r) * q                                                # (K, 3)
        idx = base[None, :, :] + self.subcell[s, poses][:, None, :]         # (n, K, 3)
        g = self.gap2
        ok = (g[idx[..., 0]] + g[idx[..., 1]] + g[idx[..., 2]]) <= self.threshold[s, poses][:, None]
        for i, p in enumerate(poses.tolist()):
            if (s, p) in self.exact:
                zlo, zhi = self.exact[(s, p)]
                lo = zlo[off[:, 0] + r, off[:, 1] + r]
                hi = zhi[off[:, 0] + r, off[:, 1] + r]
                ok[i] = (off[:, 2] >= lo) & (off[:, 2] <= hi)
        vox = self.centre_voxel[s, poses][:, None, :] + off[None, :, :]    # (n, K, 3)
        ok &= np.all((vox >= 0) & (vox < self.max_res), axis=-1)
        p_idx, k_idx = nonzero_2d(ok)
        return poses[p_idx], vox[p_idx, k_idx], k_idx

    def loose_rows(self, poses: np.ndarray, occupancy: np.ndarray) -> list[tuple[int, int]]:
        """Rows (sphere, pose) among ``poses`` whose loose test touches a SOLID voxel of ``occupancy``
        (M, M, M) that the inflated sphere does not meet: where the sub-cell looseness matters."""
        out = []
        for s in range(self.n_spheres):
            p, v, _ = self._touched_rows(s, np.asarray(poses, dtype=np.int64))
            solid = occupancy[v[:, 0], v[:, 1], v[:, 2]]
            p, v = p[solid], v[solid]
            if not len(p):
                continue
            x = self.centre[s, p]
            gap = np.maximum(0.0, np.maximum(v - x, x - (v + 1)))
            far = np.sum(gap * gap, axis=1) > exact_limit(self.rho[s, p])
            out += [(s, int(pp)) for pp in np.unique(p[far]) if (s, int(pp)) not in self.exact]
        return out

    def envelope(self, poses: np.ndarray | None = None, occupancy: np.ndarray | None = None,
                 deadline: float | None = None) -> np.ndarray:
        """(m, 3) int: every Max-res voxel some pose (default: all) may touch, unique.

        With ``occupancy`` (the Max grid), rows where the looseness matters are made exact first.
        ``deadline`` (time.perf_counter seconds) raises :class:`TimeoutError` when passed."""
        import time
        poses = np.arange(self.n_poses) if poses is None else np.asarray(poses, dtype=np.int64)
        chunk = self.chunk_poses()
        parts = []
        for start in range(0, len(poses), chunk):
            if deadline is not None and time.perf_counter() > deadline:
                raise TimeoutError("preparing the probe geometry")
            sel = poses[start:start + chunk]
            if occupancy is not None:
                self.make_exact(self.loose_rows(sel, occupancy))
            parts.append(_unique_rows(self.touched_many(sel)[1], self.max_res))
        if not parts:
            return np.zeros((0, 3), dtype=np.int64)
        return _unique_rows(np.concatenate(parts), self.max_res)

    def sphere_centres(self, pose: int) -> list[tuple[np.ndarray, float]]:
        """[(centre (3,) metres, inflated radius metres)] of each sphere at ``pose``."""
        return [(self.translate + self.centre[s, pose] * self.voxel_size, float(self.rho[s, pose] * self.voxel_size))
                for s in range(self.n_spheres)]

    def colliding_voxels(self, pose: int, occupancy: np.ndarray) -> np.ndarray:
        """(n, 3) int: touched voxels at ``pose`` that are SOLID in ``occupancy`` (M, M, M)."""
        v = self.touched(pose)
        return v[occupancy[v[:, 0], v[:, 1], v[:, 2]]]


def union_rows(a: np.ndarray, b: np.ndarray, m: int) -> np.ndarray:
    """Unique union of two (n, 3) voxel index arrays in 0..m-1."""
    return _unique_rows(np.concatenate([a.reshape(-1, 3), b.reshape(-1, 3)]), m)


def _unique_rows(v: np.ndarray, m: int) -> np.ndarray:
    """Unique (n, 3) voxel indices in 0..m-1, sorted; 1-d keys sort much faster than rows."""
    flat = np.unique((v[:, 0] * m + v[:, 1]) * m + v[:, 2])
    return np.stack([flat // (m * m), flat // m % m, flat % m], axis=1)
