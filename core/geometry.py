"""Which Max-res voxels the gripper sphere can touch at each pose, soundly for the motion.

Soundness between poses: consecutive poses are at most ``spacing`` apart, so every
point of the straight motion between them is within ``spacing / 2`` of one of the
two. A sphere of radius ``radius + spacing / 2`` at each pose therefore covers the
whole swept volume. The test is done in integers so that every backend computes
exactly the same thing from the model:

* each sphere centre (pose + the sphere's offset) in voxel units is split into its voxel ``c`` and a sub-voxel
  cell ``f`` in ``0..Q-1`` (Q sub-cells per voxel edge);
* for a probe offset ``o`` (voxel ``c + o``), the per-axis gap in 1/Q voxel units
  between the sub-cell and the voxel is ``max(0, o*Q - (f+1), f - (o+1)*Q)``,
  a lower bound of the true gap;
* the voxel is touched when the sum of squared gaps is at most ``(rho * Q)^2``,
  ``rho`` the inflated radius in voxels.

The test never misses a voxel the inflated sphere meets. It may add voxels up to
``sqrt(3) / Q`` voxel edges beyond the inflated sphere, so the total looseness is
at most ``spacing / 2 + sqrt(3) * voxel_size / Q`` metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SUBCELLS = 8  # Q


@dataclass
class Stencil:
    """The probe geometry shared by the model encoder and the Max-res check.

    The gripper is S spheres, each at a fixed offset from the pose (translation only).

    centre_voxel : (S, P, 3) int, Max-res voxel containing each sphere centre (may be outside the grid)
    subcell      : (S, P, 3) int in 0..Q-1
    reach        : R, probe offsets range over -R..R per axis (for every sphere)
    gap2         : ((2R+1) * Q,) int, squared gap by (offset + R) * Q + subcell
    threshold    : (S,) int, the largest allowed sum of squared gaps per sphere
    """

    centre_voxel: np.ndarray
    subcell: np.ndarray
    reach: int
    gap2: np.ndarray
    threshold: np.ndarray
    max_res: int
    radii: list[float]            # metres, as given
    inflated_radii: list[float]   # metres, radius + spacing / 2
    q: int = SUBCELLS

    @classmethod
    def build(cls, positions: np.ndarray, translate: np.ndarray, voxel_size: float, max_res: int,
              spheres: "list[tuple[tuple[float, float, float], float]] | float", spacing: float,
              q: int = SUBCELLS) -> "Stencil":
        """positions (P, 3) metres; translate (3,) metres; voxel_size metres (Max-res);
        spheres: [(offset (3,) metres, radius metres), ...], or one radius for a sphere at the pose."""
        if not isinstance(spheres, list):
            spheres = [((0.0, 0.0, 0.0), float(spheres))]
        pos = np.asarray(positions, dtype=float)
        cvs, subs, thresholds, r_effs = [], [], [], []
        for offset, radius in spheres:
            c = (pos + np.asarray(offset, dtype=float) - np.asarray(translate, dtype=float)) / voxel_size
            cv = np.floor(c).astype(np.int64)
            cvs.append(cv)
            subs.append(np.clip(np.floor((c - cv) * q).astype(np.int64), 0, q - 1))
            r_eff = radius + spacing / 2.0
            rho = r_eff / voxel_size
            # a hair of slack so that float rounding can only make the test more inclusive
            thresholds.append(int(np.floor((rho * q) ** 2 * (1 + 1e-12) + 1e-9)))
            r_effs.append(float(r_eff))
        reach = int(np.ceil(max(r_effs) / voxel_size)) + 1
        o = np.arange(-reach, reach + 1)[:, None]
        f = np.arange(q)[None, :]
        gap = np.maximum(0, np.maximum(o * q - (f + 1), f - (o + 1) * q))
        return cls(np.stack(cvs), np.stack(subs), reach, (gap ** 2).ravel().astype(np.int64),
                   np.array(thresholds, dtype=np.int64), max_res, [float(r) for _, r in spheres], r_effs, q)

    @property
    def n_poses(self) -> int:
        return self.centre_voxel.shape[1]

    @property
    def n_spheres(self) -> int:
        return self.centre_voxel.shape[0]

    def offsets(self) -> np.ndarray:
        """(K, 3) int: every probe offset -R..R per axis (K = (2R+1)^3), x slowest."""
        r = np.arange(-self.reach, self.reach + 1)
        return np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)

    def touched(self, pose: int) -> np.ndarray:
        """(n, 3) int: the Max-res voxels (inside the grid) the gripper may touch at ``pose``, unique."""
        return _unique_rows(self.touched_many(np.array([pose]))[1], self.max_res)

    def touched_many(self, poses: np.ndarray, sphere: "int | None" = None) -> tuple[np.ndarray, np.ndarray]:
        """For poses (n,): (pose id per touched voxel (m,), Max-res voxel (m, 3)), inside the grid only.

        All spheres (voxels touched by two spheres appear twice), or only ``sphere``."""
        poses = np.asarray(poses, dtype=np.int64)
        off = self.offsets()
        g = self.gap2
        base = (off + self.reach) * self.q                              # (K, 3)
        out_p, out_v = [], []
        for s in range(self.n_spheres) if sphere is None else [sphere]:
            idx = base[None, :, :] + self.subcell[s, poses][:, None, :]     # (n, K, 3)
            total = g[idx[..., 0]] + g[idx[..., 1]] + g[idx[..., 2]]        # (n, K)
            vox = self.centre_voxel[s, poses][:, None, :] + off[None, :, :]  # (n, K, 3)
            ok = (total <= self.threshold[s]) & np.all((vox >= 0) & (vox < self.max_res), axis=-1)
            p_idx, k_idx = np.nonzero(ok)
            out_p.append(poses[p_idx])
            out_v.append(vox[p_idx, k_idx])
        return np.concatenate(out_p), np.concatenate(out_v)

    def envelope(self, chunk: int = 256) -> np.ndarray:
        """(m, 3) int: every Max-res voxel some pose may touch (the swept envelope), unique."""
        parts = [self.touched_many(np.arange(s, min(s + chunk, self.n_poses)))[1]
                 for s in range(0, self.n_poses, chunk)]
        if not parts:
            return np.zeros((0, 3), dtype=np.int64)
        return _unique_rows(np.concatenate(parts), self.max_res)

    def colliding_voxels(self, pose: int, occupancy: np.ndarray) -> np.ndarray:
        """(n, 3) int: touched voxels at ``pose`` that are SOLID in ``occupancy`` (M, M, M)."""
        v = self.touched(pose)
        return v[occupancy[v[:, 0], v[:, 1], v[:, 2]]]


def _unique_rows(v: np.ndarray, m: int) -> np.ndarray:
    """Unique (n, 3) voxel indices in 0..m-1, sorted; 1-d keys sort much faster than rows."""
    flat = np.unique((v[:, 0] * m + v[:, 1]) * m + v[:, 2])
    return np.stack([flat // (m * m), flat // m % m, flat % m], axis=1)
