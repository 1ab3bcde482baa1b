"""An exact geometric oracle for voxcegar verdicts, written independently of the project's geometry.

Nothing here imports or mirrors ``voxcegar.core`` geometry, motion, analysis, mesh or grid code; it uses
only the scenario file format (it writes the files), the CLI and the JSON report, numpy, trimesh (to write
STL files) and ``fractions``.

Ground truth
------------
* The SOLID set is a boolean array at the Max resolution with a world frame (origin ``o``, voxel edge
  ``h``); voxel ``(i, j, k)`` is the closed box ``[o + (i, j, k) h, o + (i + 1, j + 1, k + 1) h]``.
  For ``npy`` / ``binvox`` it is the array written (padded with free voxels to a power-of-two cube,
  OR-pooled when a lower Max is asked).  For ``boxes`` and meshes made of closed boxes a voxel is SOLID iff
  the closed voxel cube meets a closed box (computed exactly with ``Fraction``), then OR-pooled.  Space
  outside the grid is free.
* The motion: the robot's poses move along straight lines between consecutive waypoints of every segment
  reachable from ``behaviour.start`` through ``behaviour.next``; every sphere centre is the pose plus its
  offset.  Contact iff some point of the motion has Euclidean distance <= radius + clearance from a sphere
  centre to a closed SOLID voxel box.

Argument (why the minimum is exact)
-----------------------------------
For a straight piece ``p(t) = a + t (b - a)``, ``t in [0, 1]``, and a box ``[lo, hi]`` the squared distance
``f(t) = sum_axis max(lo - p, 0, p - hi)^2`` is convex and piecewise quadratic; its breakpoints are the ``t``
where a coordinate crosses ``lo`` or ``hi`` (at most 6).  On each piece the active terms are fixed, so ``f``
is one quadratic ``A t^2 + B t + C`` whose minimum on the piece is at ``clamp(-B / 2A)`` (or anywhere when
``A = 0``).  The minimum of ``f`` over ``[0, 1]`` is the least of these piece minima: a closed form.

The oracle evaluates that closed form in float64 for every SOLID voxel near the piece (vectorised; the
error is far below 1e-12 m for the coordinates used here) and, whenever the float margin is within
``EXACT_BAND`` (1e-9 m) of zero, recomputes it in exact rational arithmetic (``fractions.Fraction``, from
the exact binary values of the floats in the files) for every voxel whose float squared distance is within
1e-12 m^2 of the float minimum.  So the *decision* contact / no contact is exact for the numbers written to
the scenario files (an exact tangent is contact), and the reported margin
``min distance - (radius + clearance)`` has an absolute error below 1e-12 m.  Margins beyond ``cap`` (radius
plus 0.1 m from every SOLID voxel) are reported as the cap: no voxel farther away is looked at.

Tolerances used when judging the project
----------------------------------------
* ``TOL = 1e-9`` m: an UNSAFE verdict needs margin <= TOL (the project may decide with a float tolerance);
  a SAFE verdict needs no exact contact (margin > 0); a SAFE with -TOL <= margin <= 0 is still unsound but
  counted apart as "at the boundary".
* ``TOL_REPORT = 5e-6`` m: reported positions and boxes are rounded to 1e-6 m in the JSON, so a reported
  contact must be within this of the motion and of radius + clearance of its voxel.
* ``UNKNOWN_NEAR = 1e-3`` m: an UNKNOWN verdict is acceptable only when |margin| <= this.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import tempfile
from collections import deque
from itertools import pairwise
from dataclasses import dataclass, field
from fractions import Fraction as Q
from pathlib import Path

import numpy as np

TOL = 1e-9
TOL_REPORT = 5e-6
UNKNOWN_NEAR = 1e-3
EXACT_BAND = 1e-9
CAP = 0.1

# --------------------------------------------------------------------------------------------------------
# ground truth: SOLID voxels


def boxes_truth(boxes, bmin, size, res) -> np.ndarray:
    """Closed voxel cube meets closed box, exactly. boxes: [(lo3, hi3)], bmin (3,), size, res."""
    out = np.zeros((res, res, res), dtype=bool)
    h = Q(size) / res
    for lo, hi in boxes:
        masks = []
        for a in range(3):
            o = Q(bmin[a])
            m = np.array([(o + i * h) <= Q(hi[a]) and (o + (i + 1) * h) >= Q(lo[a]) for i in range(res)])
            masks.append(m)
        out |= masks[0][:, None, None] & masks[1][None, :, None] & masks[2][None, None, :]
    return out


def pad_cube(arr: np.ndarray) -> np.ndarray:
    """Pad an array of any shape with free voxels to a power-of-two cube (the frame is kept)."""
    n = max(arr.shape)
    side = 1
    while side < n:
        side *= 2
    out = np.zeros((side,) * 3, dtype=bool)
    out[:arr.shape[0], :arr.shape[1], :arr.shape[2]] = arr.astype(bool)
    return out


def pool(arr: np.ndarray, m: int) -> np.ndarray:
    """OR-pool a cube of side n to side m (both powers of two, m <= n)."""
    n = arr.shape[0]
    f = n // m
    return arr.reshape(m, f, m, f, m, f).any(axis=(1, 3, 5))


@dataclass
class Truth:
    """SOLID voxels at the Max resolution in a world frame."""

    solid: np.ndarray  # (M, M, M) bool
    origin: tuple  # floats (exact binary values)
    h: Q  # voxel edge, exact

    @property
    def res(self) -> int:
        return self.solid.shape[0]

    def box_exact(self, idx) -> tuple[list[Q], list[Q]]:
        lo = [Q(self.origin[a]) + int(idx[a]) * self.h for a in range(3)]
        return lo, [v + self.h for v in lo]

    def boxes_float(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        idx = np.argwhere(self.solid)
        lo = np.asarray(self.origin, dtype=float)[None, :] + idx * float(self.h)
        return idx, lo, lo + float(self.h)


# --------------------------------------------------------------------------------------------------------
# distance of a straight piece to boxes: the closed form, in float (vectorised) and exact


def _piece_breaks(a, d, lo, hi):
    """(N, 8) sorted breakpoints in [0, 1] for the piece a + t d against boxes lo/hi (N, 3)."""
    n = lo.shape[0]
    ts = [np.zeros(n), np.ones(n)]
    for ax in range(3):
        if d[ax] != 0.0:
            ts.append(np.clip((lo[:, ax] - a[ax]) / d[ax], 0.0, 1.0))
            ts.append(np.clip((hi[:, ax] - a[ax]) / d[ax], 0.0, 1.0))
        else:
            ts += [np.zeros(n), np.zeros(n)]
    return np.sort(np.stack(ts, axis=1), axis=1)


def _f_float(a, d, lo, hi, t):
    """Squared distance at parameters t (N,) from a + t d to boxes (N, 3)."""
    p = a[None, :] + t[:, None] * d[None, :]
    g = np.maximum(np.maximum(lo - p, 0.0), p - hi)
    return np.einsum("ij,ij->i", g, g)


def piece_min_sq_float(a, b, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Per box: the minimum over t in [0, 1] of the squared distance, and its argmin t (closed form)."""
    a = np.asarray(a, float)
    d = np.asarray(b, float) - a
    n = lo.shape[0]
    if n == 0:
        return np.zeros(0), np.zeros(0)
    br = _piece_breaks(a, d, lo, hi)
    best = _f_float(a, d, lo, hi, np.zeros(n))
    best_t = np.zeros(n)
    for k in range(br.shape[1] - 1):
        t0, t1 = br[:, k], br[:, k + 1]
        tm = 0.5 * (t0 + t1)
        p = a[None, :] + tm[:, None] * d[None, :]
        below, above = p < lo, p > hi
        act = below | above
        A = np.where(act, d[None, :] ** 2, 0.0).sum(axis=1)
        B = (np.where(below, -2.0 * d[None, :] * (lo - a[None, :]), 0.0)
             + np.where(above, 2.0 * d[None, :] * (a[None, :] - hi), 0.0)).sum(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            tv = np.where(A > 0, -B / (2.0 * np.where(A > 0, A, 1.0)), t0)
        tv = np.clip(tv, t0, t1)
        for t in (tv, t1):
            v = _f_float(a, d, lo, hi, t)
            better = v < best
            best = np.where(better, v, best)
            best_t = np.where(better, t, best_t)
    return best, best_t


def piece_min_sq_exact(a, b, lo, hi) -> Q:
    """Exact minimum over t in [0, 1] of the squared distance from a + t (b - a) to the box [lo, hi]."""
    a = [Q(x) for x in a]
    d = [Q(y) - x for x, y in zip(a, b, strict=True)]
    lo = [Q(x) for x in lo]
    hi = [Q(x) for x in hi]
    ts = {Q(0), Q(1)}
    for ax in range(3):
        if d[ax] != 0:
            for w in (lo[ax], hi[ax]):
                t = (w - a[ax]) / d[ax]
                if 0 < t < 1:
                    ts.add(t)
    ts = sorted(ts)

    def f(t):
        s = Q(0)
        for ax in range(3):
            p = a[ax] + t * d[ax]
            g = lo[ax] - p if p < lo[ax] else (p - hi[ax] if p > hi[ax] else 0)
            s += g * g
        return s

    best = f(Q(0))
    for t0, t1 in pairwise(ts):
        tm = (t0 + t1) / 2
        A = B = Q(0)
        for ax in range(3):
            p = a[ax] + tm * d[ax]
            if p < lo[ax]:
                A += d[ax] ** 2
                B += -2 * d[ax] * (lo[ax] - a[ax])
            elif p > hi[ax]:
                A += d[ax] ** 2
                B += 2 * d[ax] * (a[ax] - hi[ax])
        tv = t0 if A == 0 else min(max(-B / (2 * A), t0), t1)
        best = min(best, f(tv), f(t1))
    return best


def point_box_dist(p, lo, hi) -> float:
    """Exact (then rounded) distance from a point to a closed box."""
    s = Q(0)
    for ax in range(3):
        x, l, u = Q(p[ax]), Q(lo[ax]), Q(hi[ax])
        g = l - x if x < l else (x - u if x > u else 0)
        s += g * g
    return math.sqrt(s)


@dataclass
class PieceResult:
    margin: float  # min distance - threshold (capped at CAP)
    contact: bool  # exact decision
    exact: bool  # decided in Fractions
    voxel: tuple | None  # a nearest voxel index
    t: float  # where (parameter along the piece)


def piece_margin(truth: Truth, vox, a, b, thr: float) -> PieceResult:
    """Margin of the piece a->b (sphere centres) against SOLID voxels; vox = truth.boxes_float()."""
    idx, lo, hi = vox
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    w = thr + CAP
    pmin = np.minimum(a, b) - w
    pmax = np.maximum(a, b) + w
    sel = np.all((hi >= pmin) & (lo <= pmax), axis=1)
    if not sel.any():
        return PieceResult(CAP, False, False, None, 0.0)
    idx, lo, hi = idx[sel], lo[sel], hi[sel]
    f, ts = piece_min_sq_float(a, b, lo, hi)
    k = int(np.argmin(f))
    fmin = float(f[k])
    dist = math.sqrt(max(fmin, 0.0))
    margin = min(dist - thr, CAP)
    if abs(dist - thr) > EXACT_BAND:
        return PieceResult(margin, dist - thr <= 0.0, False, tuple(idx[k]), float(ts[k]))
    # near the threshold: decide exactly
    cand = np.nonzero(f <= fmin + 1e-12)[0]
    best = None
    bestk = k
    for c in cand:
        lo_e, hi_e = truth.box_exact(idx[c])
        v = piece_min_sq_exact(a.tolist(), b.tolist(), lo_e, hi_e)
        if best is None or v < best:
            best, bestk = v, c
    thr_e = Q(thr)  # thr is already the float radius + clearance (see motion_margin)
    contact = best <= thr_e * thr_e
    m = math.sqrt(best) - thr
    if contact and m > 0:
        m = 0.0
    if not contact and m <= 0:
        m = 5e-324
    return PieceResult(m, contact, True, tuple(idx[bestk]), float(ts[bestk]))


def piece_first_contact(vox, a, b, thr: float) -> float | None:
    """Smallest t in [0, 1] with distance <= thr to some voxel (float, bisection on the convex f), or None."""
    idx, lo, hi = vox
    if thr <= 0:
        return None
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    pmin = np.minimum(a, b) - thr - 1e-9
    pmax = np.maximum(a, b) + thr + 1e-9
    sel = np.all((hi >= pmin) & (lo <= pmax), axis=1)
    if not sel.any():
        return None
    lo, hi = lo[sel], hi[sel]
    d = b - a
    f, tmin = piece_min_sq_float(a, b, lo, hi)
    hit = f <= thr * thr
    if not hit.any():
        return None
    lo, hi, tmin = lo[hit], hi[hit], tmin[hit]
    f0 = _f_float(a, d, lo, hi, np.zeros(lo.shape[0]))
    lo_t = np.zeros(lo.shape[0])
    hi_t = tmin.copy()
    for _ in range(60):
        mid = 0.5 * (lo_t + hi_t)
        inside = _f_float(a, d, lo, hi, mid) <= thr * thr
        hi_t = np.where(inside, mid, hi_t)
        lo_t = np.where(inside, lo_t, mid)
    first = np.where(f0 <= thr * thr, 0.0, hi_t)
    return float(first.min())


# --------------------------------------------------------------------------------------------------------
# scenes


@dataclass
class Scene:
    """A generated scenario: everything needed to write it and to judge a verdict on it."""

    name: str
    kind: str  # boxes | npy | binvox | mesh
    res: int  # the grid's own resolution (side after padding)
    max: int  # the Max to verify at
    origin: tuple
    h: float  # voxel edge at the grid's own resolution
    truth_full: np.ndarray  # SOLID at res
    spheres: list  # [(offset3, radius)]
    clearance: float | None  # None: key absent
    step: float
    segments: dict  # name -> list of waypoints (lists of 3 floats), in file order
    start: str
    next: dict | None  # None: default (file order)
    env_toml: str = ""  # the [environment] table body
    files: dict = field(default_factory=dict)  # file name -> bytes
    tags: list = field(default_factory=list)
    target: float | None = None  # the margin it was built for

    @property
    def c(self) -> float:
        return self.clearance or 0.0

    def truth(self) -> Truth:
        return Truth(pool(self.truth_full, self.max), self.origin, Q(self.h) * self.res / self.max)

    def successors(self) -> dict:
        names = list(self.segments)
        if self.next is None:
            return {n: ([names[i + 1]] if i + 1 < len(names) else []) for i, n in enumerate(names)}
        return {n: list(self.next.get(n, [])) for n in names}

    def reachable(self) -> list:
        nxt = self.successors()
        seen = [self.start]
        q = deque([self.start])
        while q:
            for t in nxt[q.popleft()]:
                if t not in seen:
                    seen.append(t)
                    q.append(t)
        return seen

    def toml(self) -> str:
        L = [f'name = "{self.name}"', "", "[environment]", self.env_toml, "", "[robot]"]
        if len(self.spheres) == 1 and all(v == 0 for v in self.spheres[0][0]) and "spheres-form" not in self.tags:
            L.append(f"radius = {_f(self.spheres[0][1])}")
        else:
            L.append("spheres = [" + ", ".join(f"{{offset = {_v(o)}, radius = {_f(r)}}}" for o, r in self.spheres)
                     + "]")
        if self.clearance is not None:
            L.append(f"clearance = {_f(self.clearance)}")
        L += ["", "[motion]", f"step = {_f(self.step)}"]
        for n, w in self.segments.items():
            L += ["", "[[motion.segment]]", f'name = "{n}"', "waypoints = [" + ", ".join(_v(p) for p in w) + "]"]
        L += ["", "[behaviour]", f'start = "{self.start}"']
        if self.next is not None:
            L.append("next = { " + ", ".join(f'{k} = [{", ".join(chr(34) + t + chr(34) for t in v)}]'
                                           for k, v in self.next.items()) + " }")
        return "\n".join(L) + "\n"

    def write(self, folder: Path) -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        for fn, data in self.files.items():
            (folder / fn).write_bytes(data)
        p = folder / "scene.toml"
        p.write_text(self.toml())
        return p


def _f(x: float) -> str:
    r = repr(float(x))
    return r if ("e" in r or "." in r or "inf" in r or "nan" in r) else r + ".0"


def _v(p) -> str:
    return "[" + ", ".join(_f(x) for x in p) + "]"


# --------------------------------------------------------------------------------------------------------
# the motion and its margin


def _legs(wps) -> list:
    w = [np.asarray(p, float) for p in wps]
    return list(pairwise(w))


@dataclass
class MotionTruth:
    margin: float  # min over reachable motion and spheres of (distance - radius - clearance), capped
    contact: bool
    exact: bool
    sphere: int | None
    segment: str | None
    per_sphere: list  # margins per sphere


def motion_margin(scene: Scene, truth: Truth | None = None, spheres=None) -> MotionTruth:
    truth = truth or scene.truth()
    vox = truth.boxes_float()
    spheres = spheres if spheres is not None else scene.spheres
    best = MotionTruth(CAP, False, False, None, None, [])
    for si, (off, r) in enumerate(spheres):
        thr = float(r) + scene.c  # the float sum, as the file's numbers give it
        off = np.asarray(off, float)
        sbest = CAP
        for seg in scene.reachable():
            for a, b in _legs(scene.segments[seg]):
                pr = piece_margin(truth, vox, a + off, b + off, thr)
                sbest = min(sbest, pr.margin)
                if (pr.contact and not best.contact) or (pr.contact == best.contact and pr.margin < best.margin):
                    best = MotionTruth(pr.margin, pr.contact, pr.exact, si, seg, best.per_sphere)
        best.per_sphere.append(sbest)
    return best


# --------------------------------------------------------------------------------------------------------
# running the CLI


def run_cli(path: Path, *, backend="explicit", base=2, max_res=8, refine="single", timeout=60.0,
            extra=()) -> tuple[int, dict | None, str]:
    """voxcegar verify in-process; (exit code, JSON report or None, stderr text)."""
    from voxcegar.core.cli import main

    fd, jp = tempfile.mkstemp(suffix=".json", prefix="vxdiff_")
    os.close(fd)
    os.unlink(jp)
    argv = ["verify", str(path), "--backend", backend, "--base", str(base), "--max", str(max_res),
            "--refine", refine, "--timeout", str(timeout), "--json", jp, "--quiet", *extra]
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse
            code = e.code if isinstance(e.code, int) else 3
        except BaseException as e:  # a crash is a finding, not a reason to stop the campaign
            code = 99
            err.write(f"uncaught {type(e).__name__}: {e}")
    rep = None
    if os.path.exists(jp):
        try:
            rep = json.loads(Path(jp).read_text())
        finally:
            os.unlink(jp)
    return code, rep, err.getvalue().strip()


# --------------------------------------------------------------------------------------------------------
# judging one run


def _locate(wps, p, s_min: float = 0.0) -> tuple[float, float]:
    """(arc length of a point of polyline wps near p, its distance): the first point at arc >= s_min that is
    within TOL_REPORT of p (polylines may run back over themselves), else the closest point overall."""
    best = (0.0, math.inf)
    first = None
    s0 = 0.0
    for a, b in _legs(wps):
        d = b - a
        L = float(np.linalg.norm(d))
        t = 0.0 if L == 0 else float(np.clip(np.dot(p - a, d) / (L * L), 0, 1))
        e = float(np.linalg.norm(a + t * d - p))
        if e < best[1] - 1e-15:
            best = (s0 + t * L, e)
        if first is None and e <= TOL_REPORT and s0 + L >= s_min - TOL_REPORT:
            # the closest point of this leg at or after s_min
            tt = t if s0 + t * L >= s_min - TOL_REPORT else (0.0 if L == 0 else min(1.0, (s_min - s0) / L))
            if float(np.linalg.norm(a + tt * d - p)) <= TOL_REPORT:
                first = (s0 + tt * L, float(np.linalg.norm(a + tt * d - p)))
        s0 += L
    return first if first is not None else best


def _length(wps) -> float:
    return sum(float(np.linalg.norm(b - a)) for a, b in _legs(wps))


def _sub(wps, s0, s1) -> list:
    """The sub-polyline of wps between arc lengths s0 <= s1, as a list of points."""
    pts = []
    acc = 0.0
    legs = _legs(wps)
    for a, b in legs:
        L = float(np.linalg.norm(b - a))
        e0, e1 = acc, acc + L
        lo, hi = max(s0, e0), min(s1, e1)
        if hi >= lo and (L > 0 or e0 >= s0 - 1e-12 and e0 <= s1 + 1e-12):
            pa = a + (b - a) * ((lo - e0) / L if L > 0 else 0.0)
            pb = a + (b - a) * ((hi - e0) / L if L > 0 else 0.0)
            if not pts:
                pts.append(pa)
            pts.append(pb)
        acc = e1
    if not pts:
        p = _point_at(wps, s0)
        pts = [p, p]
    return pts


def _point_at(wps, s) -> np.ndarray:
    acc = 0.0
    legs = _legs(wps)
    for a, b in legs:
        L = float(np.linalg.norm(b - a))
        if s <= acc + L or (a is legs[-1][0]):
            return a + (b - a) * (min(max(s - acc, 0.0), L) / L if L > 0 else 0.0)
        acc += L
    return legs[-1][1]


def cex_path(scene: Scene, steps) -> tuple[list, list[str]]:
    """The motion pieces between consecutive counterexample steps: [[points...] per step], problems."""
    probs: list[str] = []
    segs = {n: [np.asarray(p, float) for p in w] for n, w in scene.segments.items()}
    nxt = scene.successors()
    locs = []
    for i, st in enumerate(steps):
        n = st.get("segment")
        if n not in segs:
            probs.append(f"step {i} names segment {n!r} that does not exist")
            return [], probs
        s_min = locs[-1][1] if locs and locs[-1][0] == n else 0.0
        s, e = _locate(segs[n], np.asarray(st["position"], float), s_min)
        if locs and locs[-1][0] == n and s < s_min - TOL_REPORT:  # a wrap through next (n -> n)
            s, e = _locate(segs[n], np.asarray(st["position"], float), 0.0)
        if e > TOL_REPORT:
            probs.append(f"step {i} (pose {st.get('pose')}) position {st['position']} is {e:.3g} m off segment {n!r}")
        locs.append((n, s))
    if steps:
        w0 = np.asarray(scene.segments[scene.start][0], float)
        if locs[0][0] != scene.start or np.linalg.norm(np.asarray(steps[0]["position"]) - w0) > TOL_REPORT:
            probs.append(f"the counterexample does not start at the start pose {w0.tolist()} of {scene.start!r}")
    pieces = []
    for (na, sa), (nb, sb) in pairwise(locs):
        La = _length(segs[na])
        if na == nb and sb >= sa - TOL_REPORT:
            pieces.append(_sub(segs[na], sa, max(sa, sb)))
        elif nb in nxt[na] and (na != nb or sb < sa):
            if La - sa > TOL_REPORT and na != nb:
                pass  # a step across a segment boundary: the rest of a, then the start of b
            pts = _sub(segs[na], sa, La) + _sub(segs[nb], 0.0, sb)
            pieces.append(pts)
        else:
            probs.append(f"step from {na!r}@{sa:.6g} to {nb!r}@{sb:.6g} is not a motion of the scenario")
            pieces.append([_point_at(segs[na], sa), _point_at(segs[nb], sb)])
    return pieces, probs


def check_contact(scene: Scene, truth: Truth, rep: dict, fields: list | None = None) -> list[str]:
    """Problems with an UNSAFE report's counterexample.contact ([] = a real first contact).

    Hard problems (the contact is not real, or not the first) are returned; inconsistent secondary fields
    (penetration, distance) are appended to ``fields``.
    """
    probs: list[str] = []
    fields = fields if fields is not None else []
    cex = rep.get("counterexample")
    if not cex:
        return ["UNSAFE without a counterexample"]
    con = cex.get("contact")
    if not isinstance(con, dict):
        return ["counterexample.contact missing"]
    for k in ("position", "segment", "fraction", "penetration", "distance", "sphere"):
        if k not in con:
            probs.append(f"counterexample.contact.{k} missing")
    if probs:
        return probs
    si = con["sphere"]
    if not isinstance(si, int) or not 0 <= si < len(scene.spheres):
        return [f"contact.sphere = {si!r} is not a sphere index"]
    off, r = scene.spheres[si]
    off = np.asarray(off, float)
    thr = float(r) + scene.c
    P = np.asarray(con["position"], float)
    vx = cex.get("voxel") or {}
    idx = vx.get("index")
    if idx is None or vx.get("resolution") != truth.res:
        probs.append(f"voxel {vx!r} is not a Max-res ({truth.res}) voxel")
    elif not all(0 <= int(i) < truth.res for i in idx) or not truth.solid[tuple(int(i) for i in idx)]:
        probs.append(f"reported voxel {idx} is not SOLID in the ground truth")
    else:
        lo, hi = truth.box_exact(idx)
        box = vx.get("box")
        if box is None or max(abs(float(x) - float(y)) for x, y in zip(box[0] + box[1], lo + hi, strict=True)) > TOL_REPORT:
            probs.append(f"voxel box {box} is not the box of voxel {idx} ({[float(x) for x in lo]} .. "
                         f"{[float(x) for x in hi]})")
        d = point_box_dist(P.tolist(), lo, hi)
        if d > thr + TOL_REPORT:
            probs.append(f"contact position {P.tolist()} is {d:.9g} m from voxel {idx}: no contact "
                         f"(radius + clearance {thr:.9g}, {1e3 * (d - thr):.4f} mm away)")
        # penetration / distance: at the contact position (the contract), or, accepted too, the deepest
        # point of the reported step against the reported voxel (what the terminal line calls "deep")
        pen, dist = con["penetration"], con["distance"]
        steps_ = cex.get("steps") or []
        deep = thr - d
        if len(steps_) >= 2:
            a_ = np.asarray(steps_[-2]["position"], float) + off
            b_ = np.asarray(steps_[-1]["position"], float) + off
            lo_f = np.asarray([float(x) for x in lo])[None, :]
            hi_f = np.asarray([float(x) for x in hi])[None, :]
            deep = thr - math.sqrt(float(piece_min_sq_float(a_, b_, lo_f, hi_f)[0][0]))
        if not isinstance(pen, (int, float)) or pen < -TOL_REPORT or min(abs(pen - (thr - d)),
                                                                         abs(pen - deep)) > TOL_REPORT:
            fields.append(f"penetration {pen!r} is neither radius + clearance - distance at the position "
                          f"({thr - d:.9g}) nor the step's depth ({deep:.9g})")
        elif abs(pen - (thr - d)) > TOL_REPORT:
            fields.append(f"penetration {pen:.9g} is the step's depth, not at the contact position ({thr - d:.9g})")
        if not isinstance(dist, (int, float)) or min(abs(dist - (d - r)), abs(dist - max(d - r, 0.0)),
                                                     abs(dist - (r + scene.c - deep - r))) > TOL_REPORT:
            fields.append(f"distance {dist!r} is not the sphere-surface distance {d - r:.9g} at the position")
    f = con["fraction"]
    if not isinstance(f, (int, float)) or not -1e-12 <= f <= 1 + 1e-12:
        probs.append(f"fraction {f!r} not in 0..1")
    steps = cex.get("steps") or []
    if not steps:
        probs.append("counterexample.steps empty")
        return probs
    pieces, pp = cex_path(scene, steps)
    probs += pp
    Q_ = P - off  # the pose at contact
    if len(steps) == 1:
        if np.linalg.norm(Q_ - np.asarray(steps[0]["position"], float)) > TOL_REPORT:
            probs.append(f"run starts in contact but the contact {P.tolist()} is not at the first pose + offset")
        return probs
    if not pieces:
        return probs
    last = pieces[-1]
    # distance from the pose at contact to the last piece, and its arc position along it
    s_acc, best = 0.0, (math.inf, 0.0)
    for a, b in pairwise(last):
        dv = b - a
        L = float(np.linalg.norm(dv))
        t = 0.0 if L == 0 else float(np.clip(np.dot(Q_ - a, dv) / (L * L), 0, 1))
        e = float(np.linalg.norm(a + t * dv - Q_))
        if e < best[0]:
            best = (e, s_acc + t * L)
        s_acc += L
    if best[0] > TOL_REPORT:
        probs.append(f"contact position {P.tolist()} (pose {Q_.tolist()}) is {best[0]:.3g} m off the step from pose "
                     f"{steps[-2].get('pose')} to {steps[-1].get('pose')}")
    s_rep = best[1]
    seg_ok = con["segment"] in (steps[-1]["segment"], steps[-2]["segment"])
    if not seg_ok:
        probs.append(f"contact.segment {con['segment']!r} is neither the step's segment")
    elif con["segment"] in scene.segments and _locate([np.asarray(p, float) for p in scene.segments[con["segment"]]],
                                                      Q_)[1] > TOL_REPORT:
        probs.append(f"contact position is not on segment {con['segment']!r}")
    if len(last) == 2 and isinstance(f, (int, float)):
        a, b = np.asarray(steps[-2]["position"], float), np.asarray(steps[-1]["position"], float)
        if np.linalg.norm(a + f * (b - a) - Q_) > TOL_REPORT:
            probs.append(f"fraction {f} does not locate the contact on the step ({(a + f * (b - a)).tolist()} vs "
                         f"{Q_.tolist()})")
    # no earlier contact along the counterexample's path (contact deeper than TOL counts)
    vox = truth.boxes_float()
    for pi, piece in enumerate(pieces):
        acc = 0.0
        for a, b in pairwise(piece):
            L = float(np.linalg.norm(b - a))
            for sj, (o2, r2) in enumerate(scene.spheres):
                o2 = np.asarray(o2, float)
                t = piece_first_contact(vox, a + o2, b + o2, float(r2) + scene.c - TOL)
                if t is None:
                    continue
                if pi < len(pieces) - 1:
                    probs.append(f"an earlier contact: sphere {sj} on the step to pose {steps[pi + 1].get('pose')} "
                                 f"(before the reported step to pose {steps[-1].get('pose')})")
                    return probs
                if acc + t * L < s_rep - TOL_REPORT:
                    probs.append(f"an earlier contact on the same step: sphere {sj} at "
                                 f"{(a + t * (b - a) + o2).tolist()}, {s_rep - acc - t * L:.3g} m before the reported one")
                    return probs
            acc += L
    return probs


def judge(scene: Scene, mt: MotionTruth, truth: Truth, code: int, rep: dict | None, err: str) -> dict:
    """Classify one run. kind: ok | unsound | unsafe_no_contact | bad_contact | unknown | unknown_far | error."""
    out = {"code": code, "verdict": (rep or {}).get("verdict"), "margin": mt.margin, "contact": mt.contact,
           "problems": [], "fields": [], "reason": (rep or {}).get("reason"), "clearance_echo": None}
    if rep is not None:
        want = scene.c
        got = rep.get("clearance", "missing")
        out["clearance_echo"] = (got != "missing" and isinstance(got, (int, float)) and abs(got - want) <= 1e-12)
    if code == 0:
        out["kind"] = "unsound" if mt.contact else "ok"
        if mt.contact:
            out["problems"].append(f"SAFE but the motion is in contact (margin {mt.margin:.3g} m)")
    elif code == 1:
        if rep is None:
            out["kind"] = "error"
            out["problems"].append("exit 1 without a report")
            return out
        fields: list = []
        probs = check_contact(scene, truth, rep, fields)
        out["problems"] = probs
        out["fields"] = fields
        if mt.margin > TOL:
            out["kind"] = "unsafe_no_contact"
            out["problems"].insert(0, f"UNSAFE but the motion keeps {mt.margin * 1e3:.4f} mm clear")
        elif probs:
            out["kind"] = "bad_contact"
        else:
            out["kind"] = "ok"
    elif code == 2:
        out["kind"] = "unknown" if abs(mt.margin) <= UNKNOWN_NEAR else "unknown_far"
        out["problems"].append(f"UNKNOWN ({out['reason']}) at margin {mt.margin:.3g} m")
    else:
        out["kind"] = "error"
        out["problems"].append(f"exit {code}: {err.splitlines()[-1] if err else ''}")
    return out


# --------------------------------------------------------------------------------------------------------
# the random scene generator


def _dy(rng, lo, hi, q) -> float:
    """A random multiple of q in [lo, hi] (dyadic when q is)."""
    n0, n1 = math.ceil(lo / q), math.floor(hi / q)
    return float(rng.integers(n0, n1 + 1)) * q


def _binvox_bytes(arr: np.ndarray, translate, scale) -> bytes:
    n = arr.shape[0]
    head = (f"#binvox 1\ndim {n} {n} {n}\ntranslate {' '.join(_f(x) for x in translate)}\n"
            f"scale {_f(scale)}\ndata\n").encode()
    flat = arr.astype(np.uint8).transpose(0, 2, 1).ravel()  # x outermost, then z, y fastest
    out = bytearray()
    i = 0
    N = flat.size
    while i < N:
        v = flat[i]
        j = i
        while j < N and flat[j] == v and j - i < 255:
            j += 1
        out += bytes((int(v), j - i))
        i = j
    return head + bytes(out)


def _stl_bytes(boxes) -> bytes:
    import trimesh
    parts = [trimesh.creation.box(bounds=np.array([lo, hi], float)) for lo, hi in boxes]
    m = trimesh.util.concatenate(parts)
    return m.export(file_type="stl")


def _random_boxes(rng, bmin, size, h, k, q, flat_ok=True):
    out = []
    for _ in range(k):
        lo, hi = [], []
        for a in range(3):
            ext = _dy(rng, q, size * 0.35, q) if not (flat_ok and rng.random() < 0.07) else 0.0
            l = _dy(rng, bmin[a], bmin[a] + size - ext, q)
            if rng.random() < 0.5:  # snap to a voxel face: the closed-box boundary case
                l = bmin[a] + round((l - bmin[a]) / h) * h
                l = min(l, bmin[a] + size - ext)
            lo.append(l)
            hi.append(min(l + ext, bmin[a] + size))
        out.append((lo, hi))
    return out


def generate(rng: np.random.Generator, i: int, *, max_res=(4, 8, 16, 32), kinds=("boxes", "npy", "binvox", "mesh")) -> Scene:
    """One random scene (deterministic in rng). Obstacles, spheres, branches, grazing waypoints."""
    R = int(rng.choice(max_res))
    kind = str(rng.choice(list(kinds)))
    dyadic = rng.random() < 0.8
    size = float(rng.choice([0.5, 1.0, 2.0])) if dyadic else float(rng.uniform(0.4, 2.0))
    bmin = ([float(rng.choice([0.0, -0.5, 0.25, -1.0])) for _ in range(3)] if dyadic
            else [float(rng.uniform(-1, 1)) for _ in range(3)])
    h = size / R
    q = h / 4 if dyadic else h / 3.7
    tags = [kind, "dyadic" if dyadic else "float"]
    files: dict = {}
    if kind in ("boxes", "mesh"):
        nb = int(rng.integers(1, 5))
        boxes = _random_boxes(rng, bmin, size, h, nb, q, flat_ok=(kind == "boxes"))
        if kind == "mesh":
            boxes = [(lo, [max(u, l + q) for l, u in zip(lo, hi, strict=True)]) for lo, hi in boxes]
            boxes = [(lo, [min(u, b + size) for u, b in zip(hi, bmin, strict=True)]) for lo, hi in boxes]
            boxes = [(lo, hi) for lo, hi in boxes if all(u > l for l, u in zip(lo, hi, strict=True))] or \
                    [([bmin[a] + size / 2 for a in range(3)], [bmin[a] + size / 2 + h for a in range(3)])]
        if kind == "mesh":  # STL stores float32: the truth is the box the file holds
            boxes = [(np.float32(lo).astype(float).tolist(), np.float32(hi).astype(float).tolist())
                     for lo, hi in boxes]
        full = boxes_truth(boxes, bmin, size, R)
        if kind == "boxes":
            env = ("boxes = [" + ", ".join(f"{{min = {_v(lo)}, max = {_v(hi)}}}" for lo, hi in boxes) + "]\n"
                   f"bounds = {{min = {_v(bmin)}, size = {_f(size)}}}\nresolution = {R}")
        else:
            files["cell.stl"] = _stl_bytes(boxes)
            env = f'mesh = "cell.stl"\nunits = "m"\nresolution = {R}\nbounds = {{min = {_v(bmin)}, size = {_f(size)}}}'
            overlap = any(all(a[0][x] <= b[1][x] and b[0][x] <= a[1][x] for x in range(3))
                          for ii, a in enumerate(boxes) for b in boxes[ii + 1:])
            if overlap:
                tags.append("mesh-overlap")
        origin = tuple(bmin)
        side = R
    else:
        shape = (R, R, R)
        if rng.random() < 0.2:  # not a power-of-two cube: padded with free voxels
            shape = tuple(int(rng.integers(max(1, R // 2 + 1), R + 1)) for _ in range(3))
            tags.append("padded")
        arr = rng.random(shape) < float(rng.choice([0.01, 0.03, 0.1]))
        for _ in range(int(rng.integers(0, 3))):  # a block
            a0 = [int(rng.integers(0, s)) for s in shape]
            a1 = [min(s, x + int(rng.integers(1, max(2, s // 3)))) for x, s in zip(a0, shape, strict=True)]
            arr[a0[0]:a1[0], a0[1]:a1[1], a0[2]:a1[2]] = True
        if not arr.any():
            arr[tuple(s // 2 for s in shape)] = True
        if kind == "binvox":
            n = max(shape)
            cube = np.zeros((n, n, n), bool)
            cube[:shape[0], :shape[1], :shape[2]] = arr
            arr = cube
            files["cell.binvox"] = _binvox_bytes(arr, bmin, h * n)
            env = 'binvox = "cell.binvox"'
            if not dyadic:
                # binvox numbers are plain decimals: keep them short and exact-ish
                bmin = [round(x, 3) for x in bmin]
                files["cell.binvox"] = _binvox_bytes(arr, bmin, h * n)
            h = (h * n) / n
        else:
            buf = io.BytesIO()
            np.save(buf, arr)
            files["grid.npy"] = buf.getvalue()
            env = f'npy = "grid.npy"\ntranslate = {_v(bmin)}\nvoxel_size = {_f(h)}'
        full = pad_cube(arr)
        origin = tuple(bmin)
        side = full.shape[0]
    M = side if rng.random() < 0.8 or side <= 4 else side // 2
    if M > 64:
        M = 64
    sc = Scene(name=f"diff{i}", kind=kind, res=side, max=M, origin=origin, h=h, truth_full=full, spheres=[],
               clearance=None, step=0.0, segments={}, start="s0", next=None, env_toml=env, files=files, tags=tags)
    truth = sc.truth()
    _motion(rng, sc, truth, bmin, size)
    return sc


def _qsqrt(v: Q) -> float:
    """sqrt of a Fraction: exact when it is the square of a float, else the rounded root."""
    r = math.sqrt(v)
    if Q(r) * Q(r) == v:
        return r
    return r


def sphere_min_dist(sc: Scene, truth: Truth, off) -> float:
    """The distance from sphere centre path (pose + off, reachable motion) to SOLID: exact when it is a float."""
    vox = truth.boxes_float()
    idx, lo, hi = vox
    off = np.asarray(off, float)
    best_f, cands = math.inf, []
    for seg in sc.reachable():
        for a, b in _legs(sc.segments[seg]):
            f, _ = piece_min_sq_float(a + off, b + off, lo, hi)
            if f.size == 0:
                continue
            m = float(f.min())
            for c in np.nonzero(f <= m + 1e-12)[0]:
                cands.append((float(f[c]), a + off, b + off, idx[c]))
            best_f = min(best_f, m)
    if not cands:
        return math.inf
    ex = min(piece_min_sq_exact(a.tolist(), b.tolist(), *truth.box_exact(i))
             for fv, a, b, i in cands if fv <= best_f + 1e-12)
    return _qsqrt(ex)


def _motion(rng, sc: Scene, truth: Truth, bmin, size):
    hM = float(truth.h)
    ns = int(rng.choice([1, 1, 1, 2, 3]))
    spheres = []
    for k in range(ns):
        off = [0.0, 0.0, 0.0] if k == 0 else [_dy(rng, -1.5 * hM, 1.5 * hM, hM / 8) for _ in range(3)]
        spheres.append((off, float(rng.choice([0.3, 0.5, 0.75, 1.0, 1.5])) * hM))
    if ns > 1 or rng.random() < 0.1:
        sc.tags.append("spheres-form")
    c = None
    if rng.random() < 0.25:
        c = float(rng.choice([0.003, 0.005, 0.01, 0.25 * hM]))
        sc.tags.append("clearance")
    sc.clearance = c
    lo = np.asarray(bmin, float) - 0.2 * size
    hi = np.asarray(bmin, float) + 1.2 * size
    axis_aligned = rng.random() < 0.6
    q = hM / 8

    def pt():
        return [_dy(rng, float(lo[a]), float(hi[a]), q) for a in range(3)]

    def leg_from(p):
        p = list(p)
        r = rng.random()
        if r < 0.1:
            return list(p)  # a static leg
        if axis_aligned:
            a = int(rng.integers(0, 3))
            p[a] = _dy(rng, float(lo[a]), float(hi[a]), q)
            return p
        return pt()

    nseg = int(rng.integers(1, 5))
    segs: dict = {}
    parent: dict = {}
    for k in range(nseg):
        name = f"s{k}"
        if k == 0:
            start = pt()
        else:
            pk = f"s{int(rng.integers(0, k))}"
            parent[name] = pk
            start = list(segs[pk][-1])
        w = [start]
        for _ in range(int(rng.integers(1, 4))):
            w.append(leg_from(w[-1]))
        if rng.random() < 0.08:
            w = [start, list(start)]  # a static segment (zero length)
            sc.tags.append("static-seg")
        segs[name] = w
    nxt = None
    if nseg > 1 and (parent and rng.random() < 0.8):
        nxt = {n: [] for n in segs}
        for ch, pa in parent.items():
            nxt[pa].append(ch)
        # a loop back when an end meets a start
        for n in segs:
            for m in segs:
                if m not in nxt[n] and segs[n][-1] == segs[m][0] and rng.random() < 0.3:
                    nxt[n].append(m)
        if any(len(v) > 1 for v in nxt.values()):
            sc.tags.append("branch")
    else:
        # default order needs continuity: chain them
        names = list(segs)
        for a, b in pairwise(names):
            segs[b][0] = list(segs[a][-1])
    sc.segments = segs
    sc.next = nxt
    sc.start = "s0"
    sc.spheres = spheres
    # steps: fine, coarse, long
    total = sum(_length(segs[n]) for n in segs) + 1e-9
    r = rng.random()
    if r < 0.15:
        sc.step = 10.0
        sc.tags.append("long-step")
    elif r < 0.4:
        sc.step = float(rng.choice([1.0, 2.0, 4.0])) * hM
    else:
        sc.step = float(rng.choice([0.25, 0.5])) * hM
    sc.step = max(sc.step, total / 3000)
    # adversarial grazing: set one sphere's radius so the margin is a chosen target
    if rng.random() < 0.6:
        target = float(rng.choice([0.0, 0.0, 1e-4, -1e-4, 5e-4, -5e-4, 1e-3, -1e-3, 1e-2]))
        mt = motion_margin(sc, truth)
        j = int(rng.integers(0, len(spheres)))
        dj = sphere_min_dist(sc, truth, spheres[j][0])  # the min distance of sphere j's centre to SOLID
        rj = (dj - sc.c - target) if target else (dj - sc.c if sc.c else dj)
        if math.isfinite(dj) and mt.per_sphere[j] < CAP and rj > 0.05 * hM:
            spheres[j] = (spheres[j][0], rj)
            # the other spheres must stay clearer than this one
            for k in range(len(spheres)):
                if k == j:
                    continue
                dk = mt.per_sphere[k] + spheres[k][1] + sc.c
                rk = min(spheres[k][1], dk - sc.c - max(target, 0) - 2e-3)
                spheres[k] = (spheres[k][0], rk if rk > 0.05 * hM else None)
            keep = [s for s in spheres if s[1] is not None]
            sc.spheres = keep
            sc.target = target
            sc.tags.append(f"graze{target:+g}")


# --------------------------------------------------------------------------------------------------------
# a campaign: many scenes, several runs each, one row per run


EXTRA_RUNS = (("bmc", "all-at-pose"), ("bmc", "deep"), ("nusmv", "all-at-pose"), ("nusmv", "deep"))


def available_backends() -> set:
    from voxcegar.core import plugins
    out = set()
    for name, cls in plugins.backends().items():
        ok, _ = cls.availability()
        if ok:
            out.add(name)
    return out


def campaign(n: int, seed: int, folder: Path, *, subset_every: int = 7, max_res=(4, 8, 16, 32),
             extra_runs=EXTRA_RUNS, timeout: float = 60.0, progress=None,
             options: dict | None = None) -> tuple[list, list]:
    """Generate n scenes (seeded) and run each; returns (rows, scenes). Row: one run, judged. ``options``:
    backend -> its extra CLI arguments (``("-o", "word_min=2")``)."""
    rng = np.random.default_rng(seed)
    avail = available_backends()
    rows, scenes = [], []
    for i in range(n):
        sc = generate(rng, i, max_res=max_res)
        path = sc.write(folder / f"s{i:04d}")
        truth = sc.truth()
        mt = motion_margin(sc, truth)
        runs = [("explicit", "single", 2, "workflow"), ("explicit", "single", sc.max, "direct")]
        if subset_every and i % subset_every == 0:
            runs += [(b, r, 2, "workflow") for b, r in extra_runs if b in avail]
        for backend, refine, base, mode in runs:
            base = min(base, sc.max)
            import time as _t
            t0 = _t.perf_counter()
            code, rep, err = run_cli(path, backend=backend, base=base, max_res=sc.max, refine=refine,
                                     timeout=timeout, extra=(options or {}).get(backend, ()))
            j = judge(sc, mt, truth, code, rep, err)
            j.update(scene=i, path=str(path), kind_env=sc.kind, tags=" ".join(sc.tags), max=sc.max, base=base,
                     backend=backend, refine=refine, mode=mode, seconds=round(_t.perf_counter() - t0, 3),
                     target=sc.target, clearance=sc.c, exact=mt.exact)
            rows.append(j)
            if progress:
                progress(i, j)
        scenes.append(sc)
    return rows, scenes


def disagreements(rows) -> list:
    """Scenes where one run says SAFE and another UNSAFE."""
    by: dict = {}
    for r in rows:
        by.setdefault(r["scene"], set()).add(r["verdict"])
    return sorted(s for s, v in by.items() if {"safe", "unsafe"} <= v)


def summary(rows) -> dict:
    unk = [r for r in rows if r["kind"] in ("unknown", "unknown_far")]
    return {
        "scenes": len({r["scene"] for r in rows}),
        "runs": len(rows),
        "unsound (SAFE with contact)": sum(r["kind"] == "unsound" for r in rows),
        "  of which at the boundary (|margin| <= 1e-9)": sum(r["kind"] == "unsound" and abs(r["margin"]) <= TOL
                                                           for r in rows),
        "UNSAFE without contact": sum(r["kind"] == "unsafe_no_contact" for r in rows),
        "UNSAFE with an unreal contact report": sum(r["kind"] == "bad_contact" for r in rows),
        "  of which contact missing": sum(r["kind"] == "bad_contact" and
                                          any("contact missing" in p for p in r["problems"]) for r in rows),
        "UNSAFE with inconsistent penetration/distance": sum(bool(r.get("fields")) and
                                                             not any("step's depth" in f for f in r["fields"])
                                                             for r in rows),
        "UNSAFE whose penetration is the step's depth": sum(any("step's depth" in f for f in r.get("fields", []))
                                                            for r in rows),
        "UNKNOWN near the boundary (|margin| <= 1 mm)": sum(r["kind"] == "unknown" for r in rows),
        "UNKNOWN far from the boundary": sum(r["kind"] == "unknown_far" for r in rows),
        "errors (exit 3/4/6/crash)": sum(r["kind"] == "error" for r in rows),
        "clearance not echoed": sum(r["clearance_echo"] is False for r in rows),
        "scenes where backends disagree (SAFE vs UNSAFE)": len(disagreements(rows)),
        "unknown reasons": sorted({_reason_class(r["reason"]) for r in unk}),
    }


def _reason_class(reason) -> str:
    import re
    return re.sub(r"[-+]?\d[\d.e+-]*", "N", str(reason))[:120]


def read_binvox_truth(path) -> tuple[np.ndarray, tuple, float]:
    """A minimal independent binvox (v1/v2) reader: (solid [x, y, z], translate, voxel edge)."""
    raw = Path(path).read_bytes()
    pos = 0
    head = {}
    while True:
        end = raw.index(b"\n", pos)
        line = raw[pos:end].split(b"#")[0].strip() if not raw[pos:end].startswith(b"#binvox") else b""
        pos = end + 1
        if line == b"data":
            break
        if line:
            k, *v = line.split()
            head[k.decode()] = [float(x) for x in v]
    n = int(head["dim"][0])
    pairs = np.frombuffer(raw[pos:], dtype=np.uint8).reshape(-1, 2)
    flat = np.repeat(pairs[:, 0] > 0, pairs[:, 1].astype(np.int64))
    arr = flat[:n ** 3].reshape(n, n, n).transpose(0, 2, 1)  # stored x, z, y -> [x, y, z]
    s = head["scale"][0]
    return arr, tuple(head["translate"]), s / n


def scene_from_file(path, *, max_res: int) -> Scene:
    """A Scene for an existing binvox scenario (e.g. the bundled example), parsed with tomllib only."""
    import tomllib
    path = Path(path)
    doc = tomllib.loads(path.read_text())
    env = doc["environment"]
    arr, tr, h = read_binvox_truth(path.parent / env["binvox"])
    full = pad_cube(arr)
    rob = doc["robot"]
    spheres = ([((0.0, 0.0, 0.0), float(rob["radius"]))] if "radius" in rob
               else [(tuple(s["offset"]), float(s["radius"])) for s in rob["spheres"]])
    segs = {s["name"]: [list(map(float, w)) for w in s["waypoints"]] for s in doc["motion"]["segment"]}
    beh = doc.get("behaviour", {})
    return Scene(name=doc.get("name", path.stem), kind="binvox", res=full.shape[0], max=max_res, origin=tr, h=h,
                 truth_full=full, spheres=spheres, clearance=rob.get("clearance"), step=doc["motion"]["step"],
                 segments=segs, start=beh.get("start", next(iter(segs))), next=beh.get("next"))
