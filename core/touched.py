"""Per row (sphere, pose) of a stencil, the SOLID leaves of an abstraction its inflated sphere touches.

This is the data of the ``touched`` encoding. A refinement splits a few leaves and a motion refinement edits a
few rows, so :class:`TouchedRows` keeps the lists between checks and updates only what changed: a child of a
leaf lies inside it, so only the rows that touched the split leaf can touch its children, and only those rows
are tested against them; rows the stencil edited are tested again against the current leaves. The result is
the same, entry for entry, as computing the lists from scratch (:func:`touched_rows`; tested).

A row touches a leaf when the squared distance from the sphere centre to the leaf's box (Max-voxel units) is at
most ``geometry.exact_limit`` of the row's inflated radius: the exact sphere-box test plus its slack.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

from .abstraction import Abstraction, Leaf
from .geometry import Stencil, argwhere_3d, exact_limit, nonzero_2d

#: (rows x candidate leaves) tested in one vectorised pass: bounds the temporaries (3 floats each)
PAIR_BUDGET = 1 << 21
#: touching_pairs: rows per run (one bounding box), and runs meeting more leaves than LEAVES_PER_RUN go by SUBRUN
RUN, SUBRUN, LEAVES_PER_RUN = 1024, 64, 16


def solid_leaves_in(abstraction: Abstraction, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The SOLID leaves meeting the Max-voxel box [lo, hi) (3,) ints: (corner (L, 3) int, side (L,) int), in Max
    voxels. Reads only the part of each level's bitmaps inside the box, so its cost follows the box."""
    a, m = abstraction, abstraction.max_res
    lo = np.clip(np.asarray(lo, dtype=np.int64), 0, m)
    hi = np.clip(np.asarray(hi, dtype=np.int64), 0, m)
    los, sizes = [], []
    if np.any(hi <= lo):
        return np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64)
    for r in a.levels:
        s = m // r
        i0, i1 = lo // s, -(-hi // s)  # the level's cells meeting the box
        parent = None
        if r != a.base_res:  # a leaf at r has a split parent ...
            q0, q1 = i0 // 2, -(-i1 // 2)
            split = argwhere_3d(a.refined[r // 2][_box(q0, q1)])
            if not len(split):   # no leaf at r here: skip the level's (large, at fine levels) bitmap
                continue
            # read only the split parents' bounding box of the level
            i0 = np.maximum(i0, 2 * (q0 + split.min(axis=0)))
            i1 = np.minimum(i1, 2 * (q0 + split.max(axis=0) + 1))
            p0, p1 = i0 // 2, -(-i1 // 2)
            parent = a.refined[r // 2][_box(p0, p1)]
        sl = _box(i0, i1)
        mask = a.pyramid[r][sl].copy()
        if parent is not None:
            up = parent.repeat(2, 0).repeat(2, 1).repeat(2, 2)
            off = i0 - 2 * p0
            mask &= up[off[0]:off[0] + mask.shape[0], off[1]:off[1] + mask.shape[1], off[2]:off[2] + mask.shape[2]]
        if r != m:  # ... and is not split itself
            mask &= ~a.refined[r][sl]
        idx = argwhere_3d(mask)
        if len(idx):
            los.append((idx + i0) * s)
            sizes.append(np.full(len(idx), s, dtype=np.int64))
    if not los:
        return np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(los).astype(np.int64), np.concatenate(sizes)


def _box(lo: np.ndarray, hi: np.ndarray) -> tuple[slice, slice, slice]:
    return tuple(slice(int(x), int(y)) for x, y in zip(lo, hi, strict=True))  # type: ignore[return-value]


def touching_pairs(centre: np.ndarray, lim: np.ndarray, leaf_lo: np.ndarray,
                   leaf_size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which rows touch which leaves: centre (n, 3) float voxel units, lim (n,) squared reach (voxel units^2,
    negative: touches nothing), leaves (L, 3) corners and (L,) sides -> (row (k,), leaf (k,)) indices, by row,
    each row's leaves in increasing index.

    Rows come in motion order, so a run of them is close together: each run is tested only against the leaves
    its bounding box meets, and a run with many such leaves in shorter runs against theirs."""
    rows_hit, leaf_hit = [], []
    if not len(leaf_lo) or not len(centre):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    reach = np.sqrt(np.maximum(lim, 0.0))[:, None]
    leaf_hi = leaf_lo + leaf_size[:, None]
    box_lo, box_hi, there = centre - reach, centre + reach, lim >= 0   # absent rows widen no box

    def meeting(a: int, b: int, cand: np.ndarray) -> np.ndarray:
        """The leaves among ``cand`` that the box of the rows a..b-1 meets."""
        t = there[a:b]
        if not t.any():
            return cand[:0]
        lo, hi = box_lo[a:b][t].min(axis=0), box_hi[a:b][t].max(axis=0)
        return cand[np.all((leaf_lo[cand] <= hi) & (leaf_hi[cand] >= lo), axis=1)]

    def test(a: int, b: int, cand: np.ndarray) -> None:
        for a2 in range(a, b, max(1, PAIR_BUDGET // len(cand))):  # the temporaries stay within the budget
            b2 = min(b, a2 + max(1, PAIR_BUDGET // len(cand)))
            cc, clo, chi = centre[a2:b2], leaf_lo[cand], leaf_hi[cand]
            g = [np.maximum(0.0, np.maximum(clo[None, :, k] - cc[:, k, None], cc[:, k, None] - chi[None, :, k]))
                 for k in range(3)]                                                       # (n, L) per axis
            r, l_ = nonzero_2d(_dist2(g[0] * g[0], g[1] * g[1], g[2] * g[2]) <= lim[a2:b2, None])
            rows_hit.append(r + a2)
            leaf_hit.append(cand[l_])

    every = np.arange(len(leaf_lo))
    for a in range(0, len(centre), RUN):
        b = min(a + RUN, len(centre))
        cand = meeting(a, b, every)
        if len(cand) > LEAVES_PER_RUN and b - a > SUBRUN:
            for a2 in range(a, b, SUBRUN):
                sub = meeting(a2, min(a2 + SUBRUN, b), cand)
                if len(sub):
                    test(a2, min(a2 + SUBRUN, b), sub)
        elif len(cand):
            test(a, b, cand)
    if not rows_hit:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(rows_hit).astype(np.int64), np.concatenate(leaf_hit).astype(np.int64)


def solid_voxels_touched(centre: np.ndarray, lim: np.ndarray, abstraction: Abstraction,
                         rows_per_pass: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """The SOLID Max voxels each row touches (centre (n, 3) voxel units, squared reach (n,)), by the exact
    test: (row (k,), voxel (k, 3)). Descends the OR-pyramid from Base, keeping per row only the SOLID cells
    within reach (a cell out of reach holds no voxel within reach), so the cost follows the surface near each
    sphere, not the (2R+1)^3 voxels of its box."""
    a, m = abstraction, abstraction.max_res
    base = argwhere_3d(a.pyramid[a.base_res])
    rows_out, vox_out = [], []
    for start in range(0, len(centre), rows_per_pass):
        c, ll = centre[start:start + rows_per_pass], lim[start:start + rows_per_pass]
        s = m // a.base_res
        r_idx, l_idx = touching_pairs(c, ll, base * s, np.full(len(base), s, dtype=np.int64))
        row, cell = r_idx, base[l_idx]
        for lvl in a.levels[1:]:
            if not len(row):
                break
            row, cell = _solid_children_within(c, ll, row, cell, lvl, a)
        rows_out.append(row + start)
        vox_out.append(cell)
    if not rows_out:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(rows_out), np.concatenate(vox_out).reshape(-1, 3)


_KIDS = np.array([(i, j, k) for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.int64)


def _solid_children_within(c: np.ndarray, ll: np.ndarray, row: np.ndarray, cell: np.ndarray, lvl: int,
                           a: Abstraction) -> tuple[np.ndarray, np.ndarray]:
    """The SOLID children at level ``lvl`` of the pairs (row (k,), cell (k, 3) at lvl / 2) within each row's
    reach (centre c (n, 3) voxel units, squared reach ll (n,)): (row, child cell), by pair, children in order."""
    s = a.max_res // lvl
    pyr = a.pyramid[lvl]
    if pyr.flags.c_contiguous:  # the SOLID children, (cell, child) in order, by their flat index
        first = ((cell[:, 0] * 2 * lvl + cell[:, 1] * 2) * lvl + cell[:, 2] * 2)   # the child at bit 0
        idx = np.flatnonzero(pyr.reshape(-1)[first[:, None] + (_KIDS @ [lvl * lvl, lvl, 1])[None]])
        row, cell = row[idx >> 3], cell[idx >> 3] * 2 + _KIDS[idx & 7]
    else:
        row = np.repeat(row, 8)
        cell = (cell[:, None, :] * 2 + _KIDS[None]).reshape(-1, 3)
        keep = pyr[cell[:, 0], cell[:, 1], cell[:, 2]]
        row, cell = row[keep], cell[keep]
    lo = cell * s
    cr = c[row]
    gap = np.maximum(0.0, np.maximum(lo - cr, cr - (lo + s)))
    near = np.einsum("nk,nk->n", gap, gap) <= ll[row]
    return row[near], cell[near]


def rows_touching_solid_in(centre: np.ndarray, lim: np.ndarray, abstraction: Abstraction, row: np.ndarray,
                           voxel: np.ndarray, pairs_per_pass: int = 1 << 15) -> np.ndarray:
    """(n,) bool: which rows touch a SOLID voxel of the Max grid (exact test), given for each row every SOLID
    leaf of the abstraction it touches, as pairs (row (k,), a Max voxel of the leaf (k, 3)), e.g. the touched
    lists. A SOLID Max voxel a row touches lies in a SOLID leaf it touches, so the descent starts at those
    leaves, not at Base: the same answer as :func:`rows_touching_solid` for the levels above them skipped."""
    a, m = abstraction, abstraction.max_res
    out = np.zeros(len(centre), dtype=bool)
    voxel = np.asarray(voxel, dtype=np.int64).reshape(-1, 3)
    res = a.leaf_res_of(voxel)
    at_max = res == m
    out[row[at_max]] = True  # the leaf is the voxel, SOLID (the lists hold SOLID leaves only)
    for p0 in range(0, len(row), pairs_per_pass):
        rw, vx, rs = row[p0:p0 + pairs_per_pass], voxel[p0:p0 + pairs_per_pass], res[p0:p0 + pairs_per_pass]
        keep = (rs < m) & ~out[rw]
        rw, vx, rs = rw[keep], vx[keep], rs[keep]
        cur_r, cur_c = rw[:0], vx[:0]
        for lvl in a.levels[1:]:
            join = rs == lvl // 2  # pairs whose leaf is at the parent level start here
            if join.any():
                cur_r = np.concatenate([cur_r, rw[join]])
                cur_c = np.concatenate([cur_c, vx[join] // (m // (lvl // 2))])
            if len(cur_r):
                cur_r, cur_c = _solid_children_within(centre, lim, cur_r, cur_c, lvl, a)
        out[cur_r] = True
    return out


def rows_touching_solid(centre: np.ndarray, lim: np.ndarray, abstraction: Abstraction) -> np.ndarray:
    """(n,) bool: which rows touch a SOLID voxel of the Max grid, by the exact test."""
    out = np.zeros(len(centre), dtype=bool)
    out[solid_voxels_touched(centre, lim, abstraction)[0]] = True
    return out


def _pose_rows(stencil: Stencil, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pose of each row, centre (n, 3), squared reach (n,)) of every sphere at ``poses``."""
    S = stencil.n_spheres
    sph, pose = np.repeat(np.arange(S), len(poses)), np.tile(poses, S)
    return pose, stencil.centre[sph, pose], exact_limit(stencil.rho[sph, pose])


def solid_voxels_at(stencil: Stencil, abstraction: Abstraction, pose: int) -> np.ndarray:
    """(n, 3) the SOLID Max voxels some sphere at ``pose`` touches (exact test), unique, sorted."""
    _, c, lim = _pose_rows(stencil, np.array([pose]))
    vox = solid_voxels_touched(c, lim, abstraction)[1]
    return np.unique(vox, axis=0) if len(vox) else vox


def voxels_at(stencil: Stencil, pose: int) -> np.ndarray:
    """(n, 3) the Max voxels (inside the grid) some sphere at ``pose`` touches by the exact test: the probes'
    voxels, kept where the box is within the row's exact limit (the probes are a superset), unique."""
    vox = stencil.touched(pose)
    if not len(vox):
        return vox
    keep = np.zeros(len(vox), dtype=bool)
    lo = vox.astype(float)
    for s in range(stencil.n_spheres):
        c, lim = stencil.centre[s, pose], float(exact_limit(stencil.rho[s, pose]))
        gap = np.maximum(0.0, np.maximum(lo - c, c - (lo + 1.0)))
        keep |= np.einsum("nk,nk->n", gap, gap) <= lim
    return vox[keep]


def solid_leaves_at(stencil: Stencil, abstraction: Abstraction, pose: int) -> list[Leaf]:
    """The SOLID leaves of the current abstraction some sphere at ``pose`` touches (exact test), coarsest
    first, then by index."""
    _, c, lim = _pose_rows(stencil, np.array([pose]))
    lo, hi = _reach_box(c, lim)
    leaf_lo, size = solid_leaves_in(abstraction, lo, hi)
    _, l_ = touching_pairs(c, lim, leaf_lo, size)
    m = abstraction.max_res
    out = {(m // int(size[j]), tuple(int(v) // int(size[j]) for v in leaf_lo[j])) for j in np.unique(l_).tolist()}
    return [Leaf(r, idx) for r, idx in sorted(out)]  # type: ignore[arg-type]


def _reach_box(centre: np.ndarray, lim: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Max-voxel box [lo, hi) holding every voxel the rows may touch."""
    reach = np.sqrt(np.maximum(lim, 0.0))[:, None]
    return (np.floor((centre - reach).min(axis=0)).astype(np.int64) - 1,
            np.ceil((centre + reach).max(axis=0)).astype(np.int64) + 2)


class TouchedRows:
    """The touched lists of one stencil against one abstraction, kept up to date between calls of :meth:`rows`.

    Another stencil or abstraction object (the loop copies them per run) starts from scratch; the objects are
    held weakly, so a finished run's grid is not kept alive by the cache."""

    def __init__(self) -> None:
        self._stencil: Any = None
        self._abstraction: Any = None
        self._serial = -1
        self._out: Any = None   # ((stencil serial, its edits, the abstraction's log), the lists) of the last call
        # the pairs (row sphere, row pose, leaf corner, leaf side, entry voxel), one entry each; the entry voxel
        # follows from the row's centre, which never changes while the row is held (edited rows come anew)
        self._sph = self._pose = self._size = np.zeros(0, dtype=np.int64)
        self._lo = self._vox = np.zeros((0, 3), dtype=np.int64)

    def rows(self, stencil: Stencil, abstraction: Abstraction
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(first (P,), count (P,), voxel (E, 3) int, sphere (E,) int): pose p lists its entries at
        first[p] .. first[p] + count[p] - 1, sphere by sphere, each sphere's coarsest leaf first, then by corner;
        each entry is the leaf's Max voxel nearest that sphere's centre (the sphere touches it)."""
        same_a = self._abstraction is not None and self._abstraction() is abstraction
        d = stencil.derived
        if same_a and self._stencil is not None and self._stencil() is stencil:
            self._follow_refinements(abstraction)
            self._follow_edits(stencil, abstraction)
        elif same_a and d is not None and d[0] == self._serial and d[2] == self._edits:
            # the spheres changed (a cover refinement) on the stencil held, every edit of it already followed
            self._follow_spheres(stencil, abstraction)
        else:
            self._fresh(stencil, abstraction)
        state = (stencil.serial, len(stencil.edits), len(abstraction.log))
        if self._out is None or self._out[0] != state:  # else nothing changed since the last call
            self._out = (state, self._assemble(stencil))
        return self._out[1]

    def leaves_listed(self) -> int:
        """How many distinct (leaf resolution, entry voxel) pairs the last lists hold (the model's statistic)."""
        if self._out is None:
            return 0
        vox, m = self._out[1][2], self._max_res
        if not len(vox):
            return 0
        res = m // self._size
        return int(len(np.unique(res * m ** 3 + (vox[:, 0] * m + vox[:, 1]) * m + vox[:, 2])))

    def _assemble(self, stencil: Stencil) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The pairs as per-pose lists in a canonical order (pose, sphere, coarsest leaf first, corner), so an
        updated list is the same as a fresh one. The pairs are kept in that order: the next sort mostly
        merges the few pairs added since."""
        order = _canonical_order(self._pose, self._sph, self._size, self._lo, stencil)
        fresh = bool(np.any(order[1:] < order[:-1]))  # else in order already
        if fresh:  # new arrays: the lists given out before stay as they were
            self._sph, self._pose, self._lo, self._size, self._vox = (
                self._sph[order], self._pose[order], self._lo[order], self._size[order], self._vox[order])
        todo = np.flatnonzero(self._vox[:, 0] < 0)  # pairs added since (many splits drop them again first)
        if len(todo):
            vox = self._vox if fresh else self._vox.copy()  # never write into lists given out
            vox[todo] = _entry_voxel(stencil.centre[self._sph[todo], self._pose[todo]], self._lo[todo],
                                     self._size[todo])
            self._vox = vox
        P = stencil.n_poses
        count = np.bincount(self._pose, minlength=P).astype(np.int64, copy=False)
        first = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64, copy=False)
        # the held arrays are only ever replaced, never written in place (but for vox, copied above)
        return first, count, self._vox, self._sph.astype(np.int64, copy=False)

    # ------------------------------------------------------------ from scratch

    def _fresh(self, stencil: Stencil, abstraction: Abstraction) -> None:
        self._stencil, self._abstraction = weakref.ref(stencil), weakref.ref(abstraction)
        self._serial, self._edits, self._log = stencil.serial, len(stencil.edits), len(abstraction.log)
        self._max_res, self._out = abstraction.max_res, None
        c, lim = _rows_of(stencil)
        self._box = _reach_box(c, lim)
        self._leaf_lo, self._leaf_size = solid_leaves_in(abstraction, *self._box)
        r, l_ = touching_pairs(c, lim, self._leaf_lo, self._leaf_size)
        P = stencil.n_poses
        self._sph, self._pose = r // P, r % P
        self._lo, self._size = self._leaf_lo[l_], self._leaf_size[l_]
        self._vox = _entry_voxel(c[r], self._lo, self._size)

    # ------------------------------------------------------------ updates

    def _follow_refinements(self, a: Abstraction) -> None:
        """Replace each leaf split since the last call by its SOLID children, in the rows that touched it.

        Every leaf held was a leaf when it came in and splits only add, so the held leaves split since are the
        ones the abstraction now marks refined (a look-up per entry, no search of the log). Leaves split at one
        resolution are disjoint, so each resolution is one vectorised pass, coarsest first (a child split in the
        same batch is then already in the lists)."""
        m = a.max_res
        st = self._stencil()
        new = a.log[self._log:]
        self._log = len(a.log)
        kids = _KIDS
        # the pairs held drop those whose leaf split; the children's pairs collect apart, one chunk (sph, pose,
        # lo, side) per resolution (a child may split in the same batch, at the next resolution: only the last
        # chunk holds leaves of that side), so the held pairs are copied once, at the end; the order they come
        # in does not matter (_assemble sorts the pairs, each by its own key)
        drop = np.zeros(len(self._sph), dtype=bool)
        chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]] = []
        for r in sorted({leaf.res for leaf in new}):
            s = m // r
            in_set = _split_now(a, r, self._leaf_lo, self._leaf_size)
            if not in_set.any():  # FREE leaves, or ones outside every row's reach: nothing touched them
                continue
            gone = self._leaf_lo[in_set] // s                                  # (g, 3) split leaves we held
            child = (gone[:, None, :] * 2 + kids[None]).reshape(-1, 3)        # their children, at 2r
            child = child[a.pyramid[2 * r][child[:, 0], child[:, 1], child[:, 2]]]
            self._leaf_lo = np.concatenate([self._leaf_lo[~in_set], child * (s // 2)])
            self._leaf_size = np.concatenate([self._leaf_size[~in_set], np.full(len(child), s // 2, dtype=np.int64)])
            hit = _split_now(a, r, self._lo, self._size) & ~drop
            last = chunks[-1] if chunks and chunks[-1][3] == s else None
            hit_new = _split_now(a, r, last[2], np.full(len(last[2]), s, dtype=np.int64)) if last else None
            if not hit.any() and not (hit_new is not None and hit_new.any()):
                continue
            drop |= hit
            if last is not None and hit_new is not None and hit_new.any():
                keep = ~hit_new
                chunks[-1] = (last[0][keep], last[1][keep], last[2][keep], s)
                sph = np.concatenate([self._sph[hit], last[0][hit_new]])
                pose = np.concatenate([self._pose[hit], last[1][hit_new]])
                parent = np.concatenate([self._lo[hit], last[2][hit_new]]) // s
            else:
                sph, pose, parent = self._sph[hit], self._pose[hit], self._lo[hit] // s
            # each row that touched a split leaf against that leaf's 8 children: within reach and SOLID. Per
            # axis a child's gap is one of the two halves' (n, 3, 2), so the centres are read once per parent
            h = s // 2
            c, lim = st.centre[sph, pose], exact_limit(st.rho[sph, pose])
            first = parent * 2                                                  # (n, 3) the children at bit 0
            half = np.empty((len(c), 3, 2))
            for b in (0, 1):
                lo_b = (first + b) * h
                half[:, :, b] = np.maximum(0.0, np.maximum(lo_b - c, c - (lo_b + h)))
            sq = half * half
            d2 = _dist2(sq[:, 0, :, None, None], sq[:, 1, None, :, None], sq[:, 2, None, None, :])  # (n, 2, 2, 2)
            near, kid = nonzero_2d(d2.reshape(-1, 8) <= lim[:, None])
            pyr, n2 = a.pyramid[2 * r], 2 * r
            flat = ((first[:, 0] * n2 + first[:, 1]) * n2 + first[:, 2])[near] + (kids @ [n2 * n2, n2, 1])[kid]
            solid = pyr.reshape(-1)[flat] if pyr.flags.c_contiguous else pyr[np.unravel_index(flat, pyr.shape)]
            near, kid = near[solid], kid[solid]
            chunks.append((sph[near], pose[near], (first[near] + kids[kid]) * h, h))
        chunks = [ch for ch in chunks if len(ch[0])]
        if drop.any() or chunks:
            sizes = [np.full(len(ch[0]), ch[3], dtype=np.int64) for ch in chunks]
            # the entry voxels later, in _assemble: many of these pairs go again first (edits, a new start)
            self._replace(drop, _cat([ch[0] for ch in chunks], self._sph), _cat([ch[1] for ch in chunks], self._pose),
                          _cat([ch[2] for ch in chunks], self._lo), _cat(sizes, self._size),
                          _unknown_voxels(sum(len(ch[0]) for ch in chunks)))

    def _follow_edits(self, stencil: Stencil, a: Abstraction) -> None:
        """Test the rows of the poses the stencil added or changed since the last call again."""
        if len(stencil.edits) == self._edits:
            return
        poses = np.unique(np.concatenate(stencil.edits[self._edits:]))
        self._edits = len(stencil.edits)
        S = stencil.n_spheres
        sph = np.repeat(np.arange(S), len(poses))
        pose = np.tile(poses, S)
        c, lim = stencil.centre[sph, pose], exact_limit(stencil.rho[sph, pose])
        lo, hi = _reach_box(c, lim)
        if np.any(lo < self._box[0]) or np.any(hi > self._box[1]):  # beyond the leaves kept: start again
            self._fresh(stencil, a)
            return
        self._drop(np.isin(self._pose, poses))
        r, l_ = touching_pairs(c, lim, self._leaf_lo, self._leaf_size)
        self._add(sph[r], pose[r], self._leaf_lo[l_], self._leaf_size[l_], c[r])

    def _follow_spheres(self, stencil: Stencil, a: Abstraction) -> None:
        """Move to ``stencil``, made by ``Stencil.with_spheres`` from the one held (which may be gone): a kept
        sphere's rows are the old ones (copied), so its entries only take its new id and follow the leaves split
        since; a new sphere's rows are tested afresh against the current leaves; then the new stencil's edits."""
        keep = stencil.derived[1]  # type: ignore[index]  # the caller checked it
        kept = np.flatnonzero(keep >= 0)
        new_id = np.full(int(max(keep.max(initial=-1), self._sph.max(initial=-1))) + 1, -1, dtype=np.int64)
        new_id[keep[kept]] = kept
        ids = new_id[self._sph]
        self._drop(ids < 0)
        self._sph = ids[ids >= 0]
        self._stencil, self._serial, self._edits = weakref.ref(stencil), stencil.serial, 0
        self._follow_refinements(a)  # on the kept rows, which are the old ones
        sph = np.repeat(np.flatnonzero(keep < 0), stencil.n_poses)
        pose = np.tile(np.arange(stencil.n_poses), len(sph) // max(1, stencil.n_poses))
        c, lim = stencil.centre[sph, pose], exact_limit(stencil.rho[sph, pose])
        there = lim >= 0  # an absent sphere touches nothing
        sph, pose, c, lim = sph[there], pose[there], c[there], lim[there]
        if len(sph):
            lo, hi = _reach_box(c, lim)
            if np.any(lo < self._box[0]) or np.any(hi > self._box[1]):  # beyond the leaves kept: start again
                self._fresh(stencil, a)
                return
            r, l_ = touching_pairs(c, lim, self._leaf_lo, self._leaf_size)
            self._add(sph[r], pose[r], self._leaf_lo[l_], self._leaf_size[l_], c[r])
        self._follow_edits(stencil, a)

    def _drop(self, mask: np.ndarray) -> None:
        keep = ~mask
        self._sph, self._pose, self._lo, self._size, self._vox = (self._sph[keep], self._pose[keep], self._lo[keep],
                                                                  self._size[keep], self._vox[keep])

    def _replace(self, gone: np.ndarray, sph: np.ndarray, pose: np.ndarray, lo: np.ndarray, size: np.ndarray,
                 vox: np.ndarray) -> None:
        """_drop(gone) then adding the pairs (sph, pose, lo, size, entry voxel), copying the pairs once."""
        keep = ~gone
        self._sph = np.concatenate([self._sph[keep], sph])
        self._pose = np.concatenate([self._pose[keep], pose])
        self._lo = np.concatenate([self._lo[keep], lo])
        self._size = np.concatenate([self._size[keep], size])
        self._vox = np.concatenate([self._vox[keep], vox])

    def _add(self, sph: np.ndarray, pose: np.ndarray, lo: np.ndarray, size: np.ndarray, centre: np.ndarray) -> None:
        """Add the pairs of rows (sph, pose) at ``centre`` (n, 3) and leaves (lo, size)."""
        self._sph = np.concatenate([self._sph, sph])
        self._pose = np.concatenate([self._pose, pose])
        self._lo = np.concatenate([self._lo, lo])
        self._size = np.concatenate([self._size, size])
        self._vox = np.concatenate([self._vox, _entry_voxel(centre, lo, size)])


def _dist2(x2: np.ndarray, y2: np.ndarray, z2: np.ndarray) -> np.ndarray:
    """The squared distance from its per-axis squares, in one stated order (x + z, then y: what numpy's einsum
    gives on contiguous (..., 3) data here), so that every test of a row against a leaf, kept or from
    scratch, is the same float number."""
    return (x2 + z2) + y2


def _entry_voxel(centre: np.ndarray, lo: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(n, 3) int: the voxel of each leaf (corner lo (n, 3), side (n,)) nearest each centre (n, 3): it holds the
    leaf's point nearest the centre, so a sphere that touches the leaf touches that voxel."""
    hi = lo + size[:, None]
    near = np.minimum(np.maximum(centre, lo), hi)
    return np.minimum(np.maximum(np.floor(near).astype(np.int64), lo), hi - 1)


def _unknown_voxels(n: int) -> np.ndarray:
    """(n, 3) entry voxels not computed yet (-1: a voxel index is never negative); _assemble fills them."""
    return np.full((n, 3), -1, dtype=np.int64)


def _cat(parts: list[np.ndarray], like: np.ndarray) -> np.ndarray:
    """The parts one after another (none: empty, shaped and typed as ``like``)."""
    return np.concatenate(parts) if parts else like[:0]


def _split_now(a: Abstraction, r: int, lo: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(n,) bool: which of the leaves (corner (n, 3), side (n,) in Max voxels) are at resolution r and split."""
    s = a.max_res // r
    out = size == s
    idx = lo[out] >> (s.bit_length() - 1)  # corners are multiples of the side, a power of 2: // s, faster
    out[out] = a.refined[r][idx[:, 0], idx[:, 1], idx[:, 2]]
    return out


def _rows_of(stencil: Stencil) -> tuple[np.ndarray, np.ndarray]:
    """(centre (S*P, 3) voxel units, squared reach (S*P,)) by row sphere * P + pose."""
    return stencil.centre.reshape(-1, 3), exact_limit(stencil.rho.reshape(-1))


def _canonical_order(pose: np.ndarray, sph: np.ndarray, size: np.ndarray, lo: np.ndarray,
                     stencil: Stencil) -> np.ndarray:
    """The order by (pose, sphere, coarsest leaf first, corner x, y, z): one int64 key when it fits (a stable sort
    of it, fast on pairs that are mostly in order already), else a lexsort."""
    P, S, m = stencil.n_poses, stencil.n_spheres, stencil.max_res
    levels = m.bit_length() + 1
    if P * S * levels * m ** 3 >= 2 ** 62:
        return np.lexsort((lo[:, 2], lo[:, 1], lo[:, 0], -size, sph, pose))
    level = np.log2(m // size).astype(np.int64)  # 0 for a leaf of side m (the coarsest), exact for powers of 2
    key = (((pose * S + sph) * levels + level) * m + lo[:, 0]) * m * m + lo[:, 1] * m + lo[:, 2]
    return np.argsort(key, kind="stable")


def touched_rows(stencil: Stencil, abstraction: Abstraction
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The lists from scratch (what :class:`TouchedRows` keeps up to date)."""
    return TouchedRows().rows(stencil, abstraction)


def poses_touching_solid(stencil: Stencil, abstraction: Abstraction, poses: np.ndarray | None = None,
                         lists: tuple[np.ndarray, ...] | None = None) -> np.ndarray:
    """The sorted poses among ``poses`` (default all) with a sphere that touches a SOLID Max voxel (exact test
    with the stencil's inflated radii; absent spheres touch nothing).

    ``lists``: the touched lists (first, count, voxel, sphere) of this stencil and abstraction; then only their
    rows are tested (a row that touches a SOLID Max voxel touches the SOLID leaf holding it, so it is listed)."""
    if lists is None:
        p = np.arange(stencil.n_poses) if poses is None else np.unique(np.asarray(poses, dtype=np.int64))
        pose, c, lim = _pose_rows(stencil, p)
    else:
        _, count, vox, sph = lists
        pose = np.repeat(np.arange(len(count)), count)
        if poses is not None:
            keep = np.isin(pose, np.asarray(poses, dtype=np.int64))
            pose, vox, sph = pose[keep], vox[keep], sph[keep]
        # an entry's voxel is touched (it holds the leaf's point nearest the centre): SOLID, its pose is one
        occ = abstraction.grid.occupancy
        sure = np.unique(pose[occ[vox[:, 0], vox[:, 1], vox[:, 2]]])
        rest = ~np.isin(pose, sure)
        key = pose[rest] * stencil.n_spheres + sph[rest]
        row, entry_row = np.unique(key, return_inverse=True)  # the other poses' listed rows, once each
        sph, pose = row % stencil.n_spheres, row // stencil.n_spheres
        c, lim = stencil.centre[sph, pose], exact_limit(stencil.rho[sph, pose])
        # each row's listed leaves are every SOLID leaf it touches: the descent starts there
        hit = rows_touching_solid_in(c, lim, abstraction, entry_row.reshape(-1), vox[rest])
        return np.union1d(sure, pose[hit])
    return np.unique(pose[rows_touching_solid(c, lim, abstraction)])


__all__ = ["Leaf", "TouchedRows", "poses_touching_solid", "rows_touching_solid", "rows_touching_solid_in", "solid_leaves_at", "solid_leaves_in",
           "solid_voxels_at", "solid_voxels_touched", "touched_rows", "touching_pairs", "voxels_at"]
