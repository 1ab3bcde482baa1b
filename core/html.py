"""The HTML report (``voxcegar verify --report PATH.html``): one self-contained file, offline, 3D.

The page holds plotly.js (the gl3d partial bundle vendored in ``core/assets``, MIT, inline; the full bundle
of the ``plotly`` package only if that file is missing), the figure's data and the report's text; it loads nothing (a Content-Security-Policy ``default-src 'none'`` with the hashes of its
own two scripts says so to the browser). What it draws:

- the cell: the SOLID Max-res voxels within ``NEAR`` metres of the motion's spheres, merged into boxes
  (runs along z, then equal runs along y, then along x), at most ``MAX_BOXES`` of them, the nearest to the
  motion first; the page says how many voxels were left out;
- the trajectory (every segment, so every branch of the behaviour), the counterexample's path up to the
  first contact, the contact point, the contacted Max-res voxel, the robot's spheres at the contact;
- per check (a slider), the SOLID abstract voxels of the abstraction it ran on, coloured by resolution,
  and the hit leaf of that check.

Every user string (names, paths, notes) is data: HTML-escaped in the page, and in the embedded JSON
``<``, ``>``, ``&`` and the JS line separators are \\u-escaped, so no name can close a tag or a script.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import platform
from pathlib import Path
from typing import Any

import numpy as np

NEAR = 0.10          # metres beyond the spheres' reach around the motion in which the cell is drawn
MAX_BOXES = 12_000   # merged boxes of the cell drawn at most
MAX_SNAPSHOTS = 60   # abstraction steps on the slider at most (evenly chosen, first and last kept)
ASSETS = Path(__file__).resolve().parent / "assets"
PLOTLY_JS = ASSETS / "plotly-gl3d.min.js"   # npm plotly.js-gl3d-dist-min (core/assets/README.md)
PLOTLY_JS_VERSION = "4.1.1"
RES_COLOURS = ["#fde725", "#b5de2b", "#6ece58", "#35b779", "#1f9e89", "#26828e", "#31688e", "#3e4989",
               "#482878", "#440154"]  # viridis, coarse (light) to fine (dark)


# ----------------------------------------------------------------------------------------------- geometry

def merge_boxes(occ: np.ndarray) -> np.ndarray:
    """(a, b, c) bool -> (n, 2, 3) int boxes ``[lo, hi)`` in voxel indices that cover exactly the True voxels.

    Greedy and vectorised: runs along the last axis, then runs that repeat along the middle axis, then
    along the first. Disjoint, so the voxel count is the sum of the boxes' volumes.
    """
    occ = np.asarray(occ, dtype=bool)
    if not occ.any():
        return np.zeros((0, 2, 3), dtype=np.int64)
    pad = np.zeros(occ.shape[:2] + (occ.shape[2] + 2,), dtype=np.int8)
    pad[:, :, 1:-1] = occ
    d = np.diff(pad, axis=2)
    sx, sy, sz = np.nonzero(d == 1)
    ex, ey, ez = np.nonzero(d == -1)  # same order: row by row, start before its end
    # columns: x, y0, y1, z0, z1 ; merge along y, then x
    runs = np.stack([sx, sy, sy + 1, sz, ez], axis=1)
    runs = _merge(runs, key=[0, 3, 4], lo=1, hi=2)
    runs = np.concatenate([runs[:, :1], runs[:, :1] + 1, runs[:, 1:]], axis=1)  # x0, x1, y0, y1, z0, z1
    runs = _merge(runs, key=[2, 3, 4, 5], lo=0, hi=1)
    lo = runs[:, [0, 2, 4]]
    hi = runs[:, [1, 3, 5]]
    return np.stack([lo, hi], axis=1).astype(np.int64)


def _merge(r: np.ndarray, key: list[int], lo: int, hi: int) -> np.ndarray:
    """Merge rows equal in ``key`` whose [lo, hi) intervals follow each other."""
    order = np.lexsort([r[:, lo]] + [r[:, k] for k in reversed(key)])
    r = r[order]
    same = np.all(r[1:, key] == r[:-1, key], axis=1) & (r[1:, lo] == r[:-1, hi])
    start = np.concatenate([[True], ~same])
    group = np.cumsum(start) - 1
    out = r[start].copy()
    last = np.concatenate([np.flatnonzero(start)[1:] - 1, [len(r) - 1]])
    out[:, hi] = r[last, hi]
    del group
    return out


def _box_mesh(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World boxes (n, 3), (n, 3) -> vertices (8n, 3) float32 and triangles (12n, 3) int32."""
    n = len(lo)
    bits = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    v = lo[:, None, :] + bits[None] * (hi - lo)[:, None, :]
    tri = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                    [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    t = tri[None] + 8 * np.arange(n)[:, None, None]
    return v.reshape(-1, 3).astype(np.float32), t.reshape(-1, 3).astype(np.int32)


def _box_lines(lo: np.ndarray, hi: np.ndarray) -> list[list[float] | None]:
    """The 12 edges of one box as a polyline with gaps (None) for a Scatter3d."""
    c = [[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    edges = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]
    out: list[list[float] | None] = []
    for a, b in edges:
        out += [[float(x) for x in c[a]], [float(x) for x in c[b]], None]
    return out


def _sphere_mesh(centre: np.ndarray, radius: float, n: int = 14) -> tuple[np.ndarray, np.ndarray]:
    u = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    w = np.linspace(0, np.pi, n + 1)
    uu, ww = np.meshgrid(u, w)
    pts = np.stack([np.cos(uu) * np.sin(ww), np.sin(uu) * np.sin(ww), np.cos(ww)], axis=-1).reshape(-1, 3)
    tri = []
    m = 2 * n
    for i in range(n):
        for j in range(m):
            a, b, c, d = i * m + j, i * m + (j + 1) % m, (i + 1) * m + j, (i + 1) * m + (j + 1) % m
            tri += [[a, b, d], [a, d, c]]
    return (centre + radius * pts).astype(np.float32), np.asarray(tri, dtype=np.int32)


def cell_boxes(grid: Any, centres: np.ndarray, reach: float, limit: int = MAX_BOXES) -> dict[str, Any]:
    """The SOLID Max voxels within ``reach`` metres of the box around ``centres`` (n, 3), merged into boxes.

    Returns {lo, hi: (k, 3) world metres, voxels_drawn, voxels_near, voxels_total, boxes, boxes_near}."""
    m, vs, t = grid.resolution, grid.voxel_size, np.asarray(grid.translate, dtype=float)
    occ = grid.occupancy
    a = np.clip(np.floor((centres.min(axis=0) - reach - t) / vs).astype(int), 0, m)
    b = np.clip(np.ceil((centres.max(axis=0) + reach - t) / vs).astype(int), 0, m)
    sub = occ[a[0]:b[0], a[1]:b[1], a[2]:b[2]]
    boxes = merge_boxes(sub) + a[None, None, :] if sub.size else np.zeros((0, 2, 3), dtype=np.int64)
    total = int(np.count_nonzero(occ))
    near = int(np.count_nonzero(sub)) if sub.size else 0
    kept = boxes
    if len(boxes) > limit:  # the boxes nearest the motion first
        mid = (boxes[:, 0] + boxes[:, 1]) * 0.5 * vs + t
        step = max(1, len(centres) // 2000)
        probe = centres[::step]
        dist = np.full(len(mid), np.inf)
        for i in range(0, len(probe), 256):
            dd = np.linalg.norm(mid[:, None, :] - probe[None, i:i + 256, :], axis=2).min(axis=1)
            dist = np.minimum(dist, dd)
        kept = boxes[np.argsort(dist, kind="stable")[:limit]]
    drawn = int(np.prod(kept[:, 1] - kept[:, 0], axis=1).sum()) if len(kept) else 0
    return {"lo": t + kept[:, 0] * vs, "hi": t + kept[:, 1] * vs, "voxels_drawn": drawn, "voxels_near": near,
            "voxels_total": total, "boxes": len(kept), "boxes_near": len(boxes)}


# --------------------------------------------------------------------------------------------- the figure

def _typed(a: Any, kind: str) -> dict[str, str]:
    """A numpy array as plotly.js's typed-array spec (little-endian, base64): kind "f" float32, "i" indices."""
    a = np.asarray(a)
    if kind == "f":
        dt, code = "<f4", "f4"
    else:
        top = int(a.max()) if a.size else 0
        dt, code = ("<u2", "u2") if top < 1 << 16 else ("<u4", "u4")
    return {"dtype": code, "bdata": base64.b64encode(np.ascontiguousarray(a, dtype=dt).tobytes()).decode()}


def _mesh3d(x: Any, y: Any, z: Any, i: Any, j: Any, k: Any, **kw: Any) -> dict[str, Any]:
    return {"type": "mesh3d", "x": _typed(x, "f"), "y": _typed(y, "f"), "z": _typed(z, "f"),
            "i": _typed(i, "i"), "j": _typed(j, "i"), "k": _typed(k, "i"), **kw}


def _scatter3d(x: Any, y: Any, z: Any, **kw: Any) -> dict[str, Any]:
    def col(v: Any) -> Any:
        if isinstance(v, np.ndarray):
            return _typed(v, "f") if v.dtype.kind == "f" else v.tolist()
        return [None if q is None else float(q) for q in v]
    return {"type": "scatter3d", "x": col(x), "y": col(y), "z": col(z), **kw}


class _Fig:
    """The figure as plain plotly.js JSON (no plotly Python package needed). ``lazy`` traces keep only their
    style in ``data``; their arrays go in ``lazy`` and the page fills them in when the slider first shows them."""

    def __init__(self) -> None:
        self.data: list[dict[str, Any]] = []
        self.layout: dict[str, Any] = {}
        self.lazy: dict[str, dict[str, Any]] = {}

    def add_trace(self, trace: dict[str, Any], lazy: bool = False) -> None:
        if lazy:
            keys = [q for q in ("x", "y", "z", "i", "j", "k") if q in trace]
            self.lazy[str(len(self.data))] = {q: trace[q] for q in keys}
            trace = {**trace, **{q: [] for q in keys}}
        self.data.append(trace)

    def to_json_dict(self) -> dict[str, Any]:
        return {"data": self.data, "layout": self.layout, "lazy": self.lazy}


def _snapshot_leaves(snap: Any) -> list[tuple[int, np.ndarray]]:
    from .figure import solid_leaves
    values, leaf_res = snap.export()
    return solid_leaves(values, leaf_res)


# long on purpose: the traces of one 3D figure in drawing order (cell, runs, contact, spheres, slider); each block is a few lines and reads top to bottom like the picture


def build_figure(report: dict[str, Any], problem: Any, outcome: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """The plotly figure (as a dict) and facts about what it draws (for the page's notes)."""
    grid = problem.grid
    graph = problem.graph
    stencil = getattr(outcome, "stencil", None) or problem.stencil
    vs, t = grid.voxel_size, np.asarray(grid.translate, dtype=float)
    offsets = np.asarray(stencil.offsets_m, dtype=float).reshape(-1, 3)
    radii = list(stencil.radii)
    centres = (t + stencil.centre * vs).reshape(-1, 3)  # every sphere at every pose, world metres
    reach = max(radii) + float(problem.clearance) + NEAR
    cell = cell_boxes(grid, centres, reach)
    fig = _Fig()
    facts: dict[str, Any] = {"cell": cell}

    static = 0
    if cell["boxes"]:
        v, tri = _box_mesh(cell["lo"], cell["hi"])
        fig.add_trace(_mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=tri[:, 0], j=tri[:, 1], k=tri[:, 2],
                                color="#9a9a9a", opacity=1.0, flatshading=True, name="cell (SOLID Max voxels)",
                                showlegend=True, hoverinfo="skip",
                                lighting={"ambient": 0.55, "diffuse": 0.7, "specular": 0.05}))
        static += 1
    for s, (name, pts) in enumerate(zip(graph.segment_names, graph.segment_lines(), strict=True)):
        if len(pts):
            fig.add_trace(_scatter3d(x=pts[:, 0], y=pts[:, 1], z=pts[:, 2], mode="lines",
                                       line={"color": "#1f77b4", "width": 4}, name=f"segment {_e(name)}",
                                       legendgroup="trajectory", showlegend=s == 0 or len(graph.segment_names) <= 8,
                                       hovertemplate=f"segment {_e(name)}<extra></extra>"))
            static += 1
    c = report.get("counterexample")
    if c is not None:
        k = c.get("contact")
        path = [st["position"] for st in c["steps"]]
        if k is not None:
            cut = next((i for i, st in enumerate(c["steps"]) if st["pose"] == k["to_pose"]), len(path) - 1)
            path = path[:cut] + [k["position"]] if cut > 0 else [k["position"]]
        p = np.asarray(path, dtype=float)
        fig.add_trace(_scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="lines", name="counterexample run",
                                   line={"color": "#d62728", "width": 7}, hoverinfo="skip"))
        static += 1
        at = np.asarray(k["position"] if k is not None else c["position"], dtype=float)
        fig.add_trace(_scatter3d(x=[at[0]], y=[at[1]], z=[at[2]], mode="markers", name="first contact",
                                   marker={"color": "#000000", "size": 6, "symbol": "diamond"},
                                   hovertemplate="first contact<br>%{x:.4f}, %{y:.4f}, %{z:.4f} m<extra></extra>"))
        static += 1
        if c["voxel"]["box"] is not None:
            lo, hi = (np.asarray(b, dtype=float)[None] for b in c["voxel"]["box"])
            v, tri = _box_mesh(lo, hi)
            fig.add_trace(_mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=tri[:, 0], j=tri[:, 1], k=tri[:, 2],
                                    color="#ff2020", opacity=1.0, flatshading=True, name="contacted voxel",
                                    showlegend=True, hoverinfo="skip"))
            static += 1
        real = getattr(outcome, "contact", None)
        drawn = radii
        if real is not None and real.config is not None:  # an arm: its cover (as refined) at the contact
            body = getattr(outcome, "body", None) or problem.body
            at_contact = body.centres(np.asarray(real.config)[None])[:, 0, :]
            drawn = list(body.radii)
        else:
            at_contact = at[None] - offsets[k["sphere"] if k else 0] + offsets
        for s_i, (cen, r) in enumerate(zip(at_contact, drawn, strict=True)):
            v, tri = _sphere_mesh(cen, r)
            fig.add_trace(_mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=tri[:, 0], j=tri[:, 1], k=tri[:, 2],
                                    color="#ff7f0e", opacity=0.35,
                                    name="arm's spheres at the contact" if k and k.get("link") else "gripper at the contact",
                                    legendgroup="robot", showlegend=s_i == 0, hoverinfo="skip"))
            static += 1

    # the abstraction, one group of traces per check
    snaps = list(getattr(outcome, "snapshots", []) or [])
    its = report["iterations"]
    by_ref = {sn.refinements: sn for sn in snaps}
    done, steps_for = 0, []
    for it in its:
        steps_for.append((it, by_ref.get(done)))
        done += len(it["refined"])
    if len(steps_for) > MAX_SNAPSHOTS:
        pick = sorted(set(np.linspace(0, len(steps_for) - 1, MAX_SNAPSHOTS).round().astype(int).tolist()))
        facts["snapshots_left_out"] = len(steps_for) - len(pick)
        steps_for = [steps_for[i] for i in pick]
    m = grid.resolution
    levels = [1 << i for i in range(m.bit_length()) if (1 << i) <= m]
    groups: list[list[int]] = []
    labels = []
    for it, sn in steps_for:
        idx: list[int] = []
        if sn is not None:
            for r, leaves in _snapshot_leaves(sn):
                size = vs * (m // r)
                lo = t + leaves * size
                v, tri = _box_mesh(lo, lo + size)
                li = levels.index(r)
                fig.add_trace(_mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=tri[:, 0], j=tri[:, 1], k=tri[:, 2],
                                        color=RES_COLOURS[min(li, len(RES_COLOURS) - 1)], flatshading=True,
                                        opacity=0.15 + 0.55 * li / max(1, len(levels) - 1), visible=False,
                                        name=f"SOLID leaves at {r}", showlegend=True, hoverinfo="name",
                                        legendgroup=f"res{r}"), lazy=True)
                idx.append(len(fig.data) - 1)
        if it.get("hit"):
            pts = _box_lines(*it["hit"]["box"])
            fig.add_trace(_scatter3d(x=[p and p[0] for p in pts], y=[p and p[1] for p in pts],
                                       z=[p and p[2] for p in pts], mode="lines", visible=False,
                                       line={"color": "#e377c2", "width": 6},
                                       name=f"hit leaf of check {it['index']} (res {it['hit']['resolution']})"))
            idx.append(len(fig.data) - 1)
        groups.append(idx)
        labels.append(str(it["index"]))
    n = len(fig.data)
    steps = [{"method": "restyle", "label": "none",
              "args": [{"visible": [True] * static + [False] * (n - static)}]}]
    for g, lab in zip(groups, labels, strict=True):
        vis = [True] * static + [False] * (n - static)
        for i in g:
            vis[i] = True
        steps.append({"method": "restyle", "label": lab, "args": [{"visible": vis}]})
    active = 0  # the cell, the motion and the contact first; the slider shows the abstraction of each check
    # the view is the region around the motion (the grid's cube clipped to it): coarse leaves reach far beyond
    lo = np.maximum(centres.min(axis=0) - reach, t)
    hi = np.minimum(centres.max(axis=0) + reach, t + grid.scale)
    axis: dict[str, dict[str, Any]] = {ax: {"title": {"text": f"{ax} (m)"}, "range": [float(lo[n]), float(hi[n])]}
            for n, ax in enumerate("xyz")}
    axis_style = {"backgroundcolor": "#E5ECF6", "gridcolor": "white", "linecolor": "white", "showbackground": True,
                  "ticks": "", "zerolinecolor": "white", "gridwidth": 2}  # plotly's default template, 3D part
    for a in axis.values():
        a.update(axis_style)
    fig.layout.update(
        scene={"aspectmode": "manual", "aspectratio": {ax: float((hi[n] - lo[n]) / (hi - lo).max())
                                                       for n, ax in enumerate("xyz")},
               "xaxis": axis["x"], "yaxis": axis["y"], "zaxis": axis["z"],
               "camera": {"eye": {"x": 1.05, "y": -1.2, "z": 0.75}}},
        margin={"l": 0, "r": 0, "t": 10, "b": 0}, height=640, paper_bgcolor="#ffffff",
        legend={"x": 0.0, "y": 1.0, "bgcolor": "rgba(255,255,255,0.7)"},
        sliders=[{"active": active, "currentvalue": {"prefix": "abstraction of check: "}, "pad": {"t": 0, "b": 10},
                  "steps": steps}] if groups else [],
    )
    facts["range"] = [lo.tolist(), hi.tolist()]
    facts["lazy_traces"] = len(fig.lazy)
    return fig.to_json_dict(), facts


# ------------------------------------------------------------------------------------------------ the page

def _e(text: Any) -> str:
    """HTML-escaped text (quotes too)."""
    return html.escape(str(text), quote=True)


def _js_json(obj: Any) -> str:
    """JSON that is safe inside a <script>: no '<', '>', '&' or line separators left raw."""
    s = json.dumps(obj, default=_json_default, separators=(",", ":"))
    for a, b in (("<", "\\u003c"), (">", "\\u003e"), ("&", "\\u0026"), ("\u2028", "\\u2028"),
                 ("\u2029", "\\u2029")):
        s = s.replace(a, b)
    return s


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)


def plotly_js_source() -> tuple[str, str]:
    """(plotly.js source, what it is): the vendored gl3d bundle, else the ``plotly`` package's full bundle."""
    if PLOTLY_JS.is_file():
        return PLOTLY_JS.read_text(encoding="utf-8"), _plotly_label()
    try:
        from plotly.offline import get_plotlyjs
    except ImportError:
        raise RuntimeError(f"{PLOTLY_JS} is missing (a broken install) and the plotly package is not "
                           f"installed: reinstall voxcegar") from None
    return get_plotlyjs(), _plotly_label()


def _plotly_label() -> str:
    if PLOTLY_JS.is_file():
        return f"plotly.js {PLOTLY_JS_VERSION} (gl3d bundle, vendored)"
    return f"plotly.js from the plotly package {_version('plotly')} (full bundle)"


def versions(report: dict[str, Any]) -> dict[str, str]:
    from importlib import metadata
    out = {"voxcegar": _version("voxcegar"), "python": platform.python_version(), "numpy": np.__version__,
           "plotly": _plotly_label(), "backend": f"{report.get('backend')} ({report.get('backend_detail')})"}
    del metadata
    return out


def _version(dist: str) -> str:
    from importlib import metadata
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "unknown"


_STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#1b1b1b;background:#fff}
header{padding:14px 22px 8px;border-bottom:1px solid #ddd}
h1{margin:0;font-size:22px} h2{font-size:17px;margin:22px 0 6px}
.v-safe{color:#137a2a}.v-unsafe{color:#c01818}.v-unknown{color:#a66a00}
#verdict{font-size:16px;margin:6px 0 2px;font-weight:600} .sub{color:#555;margin:2px 0}
main{padding:0 22px 30px} #plot{width:100%;height:640px}
table{border-collapse:collapse;font-size:13px} td,th{border-bottom:1px solid #e4e4e4;padding:3px 8px;text-align:right}
th{background:#f4f4f4} td.l,th.l{text-align:left} pre{background:#f6f6f6;padding:10px;overflow:auto;font-size:12px}
ul{margin:4px 0;padding-left:20px} .warn{color:#a66a00}
"""

_PROBE = """
(function(){var b=document.body,v=0,e=[];
document.addEventListener('securitypolicyviolation',function(x){v++;b.dataset.cspViolations=v;
 b.dataset.cspLast=x.violatedDirective+' '+x.blockedURI;});
window.addEventListener('error',function(x){e.push(String(x.message));b.dataset.errors=e.join(' | ');});
})();
"""

_DRAW = """
(function(){var b=document.body,t0=performance.now();
try{var fig=FIGURE;
 var lazy=fig.lazy||{},T={f4:Float32Array,u2:Uint16Array,u4:Uint32Array};
 function dec(s){var b=atob(s.bdata),u=new Uint8Array(b.length);for(var i=0;i<b.length;i++)u[i]=b.charCodeAt(i);
  return new T[s.dtype](u.buffer);}
 function fill(gd){var ids=[],up={};Object.keys(lazy).forEach(function(k){var i=+k;
   if(gd.data[i]&&gd.data[i].visible===true){var a=lazy[k];delete lazy[k];ids.push(i);
    Object.keys(a).forEach(function(q){(up[q]=up[q]||[]).push(dec(a[q]));});}});
  if(ids.length)Plotly.restyle(gd,up,ids);}
 Plotly.newPlot('plot',fig.data,fig.layout,{displaylogo:false,responsive:true,plotGlPixelRatio:Math.max(1,window.devicePixelRatio||1),
  modeBarButtonsToRemove:['resetCameraLastSave3d']}).then(function(gd){
  gd.on('plotly_restyle',function(){fill(gd);});
  requestAnimationFrame(function(){requestAnimationFrame(function(){
   var c=gd.querySelector('canvas');var gl=c&&(c.getContext('webgl')||c.getContext('experimental-webgl'));
   b.dataset.canvas=c?(c.width+'x'+c.height):'none';b.dataset.webgl=gl?'yes':'no';
   b.dataset.renderMs=String(Math.round(performance.now()-t0));
   b.dataset.loadMs=String(Math.round(performance.now()));
   b.dataset.resources=String(performance.getEntriesByType('resource').length);
   b.dataset.rendered='1';});});
 },function(err){b.dataset.errors=(b.dataset.errors||'')+' plot: '+err;b.dataset.rendered='error';});
}catch(err){b.dataset.errors=(b.dataset.errors||'')+' '+err;b.dataset.rendered='error';}
})();
"""


# long on purpose: one page template filled in order (head, verdict, figure, tables, data); splitting it would scatter the markup


def render_html(report: dict[str, Any], problem: Any, outcome: Any, scenario_text: str | None = None) -> str:
    """The whole page as a string."""
    from .report import meaning_notes, verdict_text, what_next

    fig, facts = build_figure(report, problem, outcome)
    v = report["verdict"]
    cell = facts["cell"]
    left = cell["voxels_total"] - cell["voxels_drawn"]
    cell_note = (f"The cell: {cell['voxels_drawn']} SOLID Max-res voxels within {NEAR:g} m of the spheres' reach "
                 f"around the motion, merged into {cell['boxes']} boxes")
    if cell["boxes"] < cell["boxes_near"]:
        cell_note += (f"; {cell['boxes_near'] - cell['boxes']} more boxes near the motion "
                      f"({cell['voxels_near'] - cell['voxels_drawn']} voxels) left out, over the cap of {MAX_BOXES}, "
                      f"the farthest from the motion first")
    cell_note += (f". Left out: {left} of the grid's {cell['voxels_total']} SOLID voxels (farther from the motion)."
                  if left else ". Nothing of the grid is left out.")
    if facts.get("snapshots_left_out"):
        cell_note += f" The slider shows {MAX_SNAPSHOTS} of the checks, evenly chosen ({facts['snapshots_left_out']} left out)."
    if not getattr(outcome, "snapshots", None):
        cell_note += " The run kept no snapshots of the abstraction: the slider has none."
    tip = what_next(report)
    rows = []
    for it in report["iterations"]:
        hit = it.get("hit")
        rows.append("<tr>" + "".join(f"<td>{_e(x)}</td>" for x in (
            it["index"], it["leaves"], it["leaves_in_model"], f"{it['seconds']:.3f}")) +
            f"<td class=l>{_e(it['verdict'])}</td>" + "".join(f"<td>{_e(x)}</td>" for x in (
                it.get("length") or "", "" if it.get("pose") is None else it["pose"],
                f"{hit['resolution']}:{','.join(map(str, hit['index']))}" if hit else "",
                len(it.get("refined") or []) or "", len(it.get("motion") or []) or "")) + "</tr>")
    c = report.get("counterexample")
    details = []
    if c is not None:
        k = c.get("contact") or {}
        if k:
            details.append(f"first contact {k['fraction'] * 100:.1f} % of the way from pose {k['from_pose']} to "
                           f"{k['to_pose']} (global pose ids, as in the JSON), "
                           f"{'link ' + repr(k['link']) if k.get('link') else 'sphere ' + str(k['sphere'])}, distance "
                           f"{k['distance']:.6g} m, penetration {k['penetration']:.6g} m")
        details.append(f"run of length {c['length']}, violating step {c['violating_step']}, ends at pose {c['pose']} "
                       f"of segment {c['segment']!r}")
        if c["voxel"]["index"] is not None:
            details.append(f"contacted voxel {tuple(c['voxel']['index'])} at Max-resolution "
                           f"{c['voxel']['resolution']}, box {c['voxel']['box'][0]} .. {c['voxel']['box'][1]} m")
        details.append(f"hit leaf of the last check: resolution {c['hit_leaf']['resolution']}, index "
                       f"{tuple(c['hit_leaf']['index'])}")
    run = [("scenario file", report.get("scenario")), ("name", report.get("name")),
           ("backend", f"{report.get('backend')} ({report.get('backend_detail')})"),
           ("base / max", f"{report.get('base')} / {report.get('max')}"), ("refine", report.get("refine")),
           ("encoding", report.get("encoding")), ("paper mode", report.get("paper_mode")),
           ("clearance", f"{report.get('clearance')} m"), ("spheres", report.get("spheres")),
           ("poses", f"{report.get('poses')} sampled, {report.get('poses_refined')} after motion refinement"),
           ("checks", len(report["iterations"])), ("refinements", f"{report.get('refinements')} voxel, "
                                                                  f"{report.get('motion_refinements')} motion"),
           ("time", f"{report.get('seconds')} s in the loop, {report.get('seconds_total', '?')} s in all")]
    vers = versions(report)
    notes = meaning_notes(report)
    warnings = report.get("warnings") or []
    parts = [
        "<!doctype html>", '<html lang="en"><head><meta charset="utf-8">',
        "CSP_PLACEHOLDER",
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>voxcegar: {_e(report.get('name'))}: {_e(v.upper())}</title>",
        f"<style>{_STYLE}</style></head>",
        f'<body data-verdict="{_e(v)}">',
        "<script>PROBE_PLACEHOLDER</script>",
        "<header>",
        f'<h1 class="v-{_e(v)}">{_e(v.upper())} <span class=sub style="font-size:15px;font-weight:400">'
        f"{_e(report.get('name'))}</span></h1>",
        f'<p id="verdict" class="v-{_e(v)}">{_e(verdict_text(report))}</p>',
        f"<p class=sub>proof: {_e(report.get('proof') or 'none')}"
        + (f"; reason: {_e(report.get('reason'))}" if report.get("reason") else "") + "</p>",
        f"<p class=sub>{_e(tip)}</p>" if tip else "",
        "</header><main>",
        '<div id="plot"></div>',
        f"<p class=sub>Drag to orbit, scroll to zoom, click a legend entry to hide it; the slider steps through the "
        f"abstraction each check ran on (SOLID abstract voxels coloured by resolution, light = coarse; the pink "
        f"wire box is the leaf that check hit). {_e(cell_note)}</p>",
        "<h2>Counterexample</h2><ul>" + "".join(f"<li>{_e(d)}</li>" for d in details) + "</ul>" if details else "",
        "<h2>Iterations</h2><table><tr>" + "".join(
            f"<th{' class=l' if h == 'result' else ''}>{h}</th>" for h in
            ("#", "leaves", "listed", "seconds", "result", "length", "pose", "hit res:index", "split", "motion"))
        + "</tr>" + "".join(rows) + "</table>",
        "<h2>Notes</h2><ul>" + ("".join(f"<li>{_e(n)}</li>" for n in notes) or "<li>none</li>") + "</ul>",
        "<h2>Warnings</h2><ul>" + ("".join(f"<li class=warn>{_e(w)}</li>" for w in warnings) or "<li>none</li>")
        + "</ul>",
        "<h2>Run</h2><table>" + "".join(f"<tr><th class=l>{_e(a)}</th><td class=l>{_e(b)}</td></tr>" for a, b in run)
        + "</table>",
        ("<h2>Scenario file</h2><pre>" + _e(scenario_text) + "</pre>") if scenario_text is not None else "",
        "<h2>Versions</h2><table>" + "".join(f"<tr><th class=l>{_e(a)}</th><td class=l>{_e(b)}</td></tr>"
                                            for a, b in vers.items()) + "</table>",
        "<h2>The JSON report</h2><p class=sub>Embedded below as data (application/json, id report).</p>",
        f'<script type="application/json" id="report">{_js_json(report)}</script>',
        "</main>",
        "<script>PLOTLY_PLACEHOLDER</script>",
        "<script>DRAW_PLACEHOLDER</script>",
        "</body></html>",
    ]
    page = "\n".join(p for p in parts if p)
    plotly_js, _ = plotly_js_source()
    if "</script" in plotly_js.lower():  # cannot close our tag early: '<\/' means '/' to JavaScript
        import re
        plotly_js = re.sub(r"</(script)", r"<\\/\1", plotly_js, flags=re.IGNORECASE)
    draw = _DRAW.replace("FIGURE", _js_json(fig))
    scripts = [_PROBE, plotly_js, draw]
    hashes = " ".join(f"'sha256-{base64.b64encode(hashlib.sha256(s.encode('utf-8')).digest()).decode()}'"
                      for s in scripts)
    csp = (f'<meta http-equiv="Content-Security-Policy" content="default-src \'none\'; script-src {hashes}; '
           f"style-src 'unsafe-inline'; img-src data: blob:; font-src data:\">")
    # placeholders last, each once, so no user text can ever be taken for one
    head, _, tail = page.partition("CSP_PLACEHOLDER")
    page = head + csp + tail
    for key, s in (("PROBE_PLACEHOLDER", _PROBE), ("PLOTLY_PLACEHOLDER", plotly_js), ("DRAW_PLACEHOLDER", draw)):
        i = page.rindex(f"<script>{key}</script>")
        page = page[:i] + f"<script>{s}</script>" + page[i + len(f"<script>{key}</script>"):]
    return page


def write_html(report: dict[str, Any], problem: Any, outcome: Any, path: str | Path,
               scenario_text: str | None = None) -> Path:
    """Write the self-contained report page; returns the path."""
    path = Path(path)
    path.write_text(render_html(report, problem, outcome, scenario_text), encoding="utf-8")
    return path
