"""The evolution of the abstract grid, as the paper's figure: start, middle and final abstraction.

Each panel is a 3D view of one snapshot of the loop (``run(..., snapshots=True)``): every
SOLID abstract voxel (leaf) drawn as a box at its true size, coloured by its
Voxel-resolution (coarse leaves lighter and more transparent, so that the fine ones inside
the scene stay visible); the trajectory (the sphere centre along every segment of the
behaviour); and, for the check that ran on that abstraction, the violating pose (red star,
with the sphere's outline) and the hit abstract voxel (red wire box). The final panel of
an UNSAFE run also fills the colliding Max-res voxel in red.

Drawing leaves as boxes, not the Max-res voxels they cover, keeps the figure exact and fast:
a run has base^3 + 7 * refinements leaves, a few hundred boxes at Max 128.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

FIGSIZE = (16.5, 6.0)   # inches
DPI = 100               # so the PNG is 1650 x 600 pixels
PLAIN: dict[str, Any] = {"parse_math": False, "usetex": False}  # text properties for data (names): no mathtext, no TeX
NAME_LIMIT = 100        # characters of the scenario name shown in the title

# a unit cube: 6 faces, 4 corners each
_FACES = np.array([
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
    [[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]], [[0, 1, 0], [1, 1, 0], [1, 1, 1], [0, 1, 1]],
    [[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]], [[1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 0, 1]],
], dtype=float)
_EDGES = [(0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4), (0, 4), (1, 5), (2, 6), (3, 7)]


def solid_leaves(values: np.ndarray, leaf_res: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """A snapshot at Max-res -> [(res, (n, 3) int indices of its SOLID leaves at that resolution)], coarsest first.

    values : (M, M, M) bool, the value of the leaf holding each Max voxel
    leaf_res : (M, M, M) int, the resolution of that leaf
    """
    m = values.shape[0]
    out = []
    for r in sorted(int(v) for v in np.unique(leaf_res)):
        s = m // r
        corner_res, corner_val = leaf_res[::s, ::s, ::s], values[::s, ::s, ::s]
        idx = np.argwhere((corner_res == r) & corner_val)  # a leaf at r is exactly one s-block
        if len(idx):
            out.append((r, idx))
    return out


def pick_snapshots(n: int) -> list[int]:
    """Start, middle and final snapshot indices (fewer when the run had fewer)."""
    return sorted({0, n // 2, n - 1}) if n else []


# long on purpose: three panels drawn by one loop body in drawing order (leaves, trajectory, hit, labels)


def draw_evolution(problem: Any, outcome: Any, path: str | Path) -> Path:
    """Write the three-panel PNG for a run made with ``snapshots=True``; returns the path.

    problem : voxcegar.core.loop.Problem (Max grid, pose graph, stencil)
    outcome : voxcegar.core.loop.Outcome with ``snapshots``
    """
    import matplotlib
    from matplotlib import cm, colors
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    snaps = outcome.snapshots
    if not snaps:
        raise ValueError("the outcome has no snapshots: run the loop with snapshots=True")
    grid, graph = problem.grid, problem.graph
    m = grid.resolution
    vs = grid.voxel_size
    lo = np.asarray(grid.translate, dtype=float)
    levels = [r for r in (1 << i for i in range(m.bit_length())) if r <= m]
    base = min(int(snaps[0].export()[1].min()), m)
    levels = [r for r in levels if r >= base]
    cmap = matplotlib.colormaps["plasma_r"].resampled(len(levels))
    norm = colors.BoundaryNorm(np.arange(len(levels) + 1) - 0.5, len(levels))
    colour = {r: cmap(norm(i)) for i, r in enumerate(levels)}

    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    picks = pick_snapshots(len(snaps))
    labels = ["start", "middle", "final"] if len(picks) == 3 else ["start", "final"][-len(picks):] \
        if len(picks) == 2 else ["final"]
    extent = float(grid.scale)
    for k, (si, label) in enumerate(zip(picks, labels, strict=True)):
        refinements = snaps[si].refinements
        values, leaf_res = snaps[si].export()
        it = outcome.iterations[si] if si < len(outcome.iterations) else None
        ax = fig.add_subplot(1, 3, k + 1, projection="3d", computed_zorder=False)
        polys, face_colours = [], []
        n_solid = 0
        for r, idx in solid_leaves(values, leaf_res):
            size = vs * (m // r)
            corners = lo + idx[:, None, None, :] * size + _FACES[None] * size  # (n, 6, 4, 3)
            polys.append(corners.reshape(-1, 4, 3))
            c = np.array(colour[r])
            c[3] = 0.12 + 0.75 * (levels.index(r) / max(1, len(levels) - 1))  # coarse: see-through
            face_colours.append(np.repeat(c[None], len(corners) * 6, axis=0))
            n_solid += len(idx)
        if polys:
            pc = Poly3DCollection(np.concatenate(polys), facecolors=np.concatenate(face_colours),
                                  edgecolors=(0.2, 0.2, 0.2, 0.25), linewidths=0.2)
            ax.add_collection3d(pc)
        # the trajectory, drawn step by step (NaN rows break a segment's line where its steps do not join)
        for pts in graph.segment_lines():
            if len(pts):
                ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], color="#1f77b4", lw=1.6, zorder=5)
        start = graph.positions[graph.start]
        ax.scatter(*start, color="#1f77b4", marker="o", s=25, zorder=6)
        note = ""
        if it is not None and it.pose is not None:
            # the loop's own copy knows the poses its motion refinement added
            refined_graph = getattr(outcome, "graph", None) or graph
            p = refined_graph.positions[it.pose]
            ax.scatter(*p, color="red", marker="*", s=160, edgecolors="black", linewidths=0.5, zorder=10)
            for centre, radius in _spheres(getattr(outcome, "stencil", None) or problem.stencil, it.pose):
                _sphere(ax, centre, radius)
            if it.hit:
                hlo, hhi = (np.asarray(v, dtype=float) for v in it.hit["box"])
                ax.add_collection3d(Line3DCollection(_box_edges(hlo, hhi), colors="red", linewidths=1.8, zorder=9))
            note = f"\ncheck {it.index}: {it.verdict}, pose {it.pose}, hit voxel at res {it.hit['resolution']}" \
                if it.hit else f"\ncheck {it.index}: {it.verdict}, pose {it.pose}"
        elif it is not None:
            note = f"\ncheck {it.index}: {it.verdict}"
        if label == "final" and outcome.real_voxel is not None:
            v = np.asarray(outcome.real_voxel, dtype=float)
            cube = lo + (v + _FACES) * vs
            ax.add_collection3d(Poly3DCollection(cube, facecolors="red", edgecolors="darkred", zorder=11))
        n_leaves = base ** 3 + 7 * refinements  # each split adds 7 leaves
        ax.set_title(f"{label}: {refinements} refinements, {n_leaves} leaves, {n_solid} SOLID{note}", fontsize=9,
                     **PLAIN)
        ax.set_xlim(lo[0], lo[0] + extent)
        ax.set_ylim(lo[1], lo[1] + extent)
        ax.set_zlim(lo[2], lo[2] + extent)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=24, azim=-58)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
        ax.set_zlabel("z (m)", fontsize=8)
        ax.tick_params(labelsize=7)
    sm = cm.ScalarMappable(norm=norm, cmap=cmap)
    cb = fig.colorbar(sm, cax=fig.add_axes((0.925, 0.18, 0.012, 0.6)), ticks=range(len(levels)))
    cb.ax.set_yticklabels([str(r) for r in levels])
    cb.set_label("Voxel-resolution of the SOLID abstract voxel")
    verdict = outcome.verdict.value.upper()
    fig.suptitle(f"{display_name(problem.name)}: evolution of the abstract grid, Base {base}, Max {m} ({verdict}); "
                 "blue: trajectory, red star: violating pose, red box: hit voxel, red cube: colliding Max-res voxel",
                 fontsize=11, **PLAIN)  # the name is data: "$x^$" is shown as typed, not parsed as mathtext
    fig.subplots_adjust(left=0.0, right=0.9, bottom=0.02, top=0.86, wspace=0.06)
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    return path


def display_name(text: Any, limit: int = NAME_LIMIT) -> str:
    """A scenario name as one line of at most ``limit`` characters: newlines and control characters become
    spaces, a longer name ends in an ellipsis. Drawn with :data:`PLAIN`, so ``$``, ``\\`` and ``{}`` stay literal."""
    one = " ".join("".join(ch if ch.isprintable() else " " for ch in str(text)).split())
    return one if len(one) <= limit else one[:limit - 1] + "\u2026"


def _box_edges(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return np.array([[c[a], c[b]] for a, b in _EDGES])


def _spheres(stencil: Any, pose: int) -> list[tuple[np.ndarray, float]]:
    """(centre (3,) metres, inflated radius metres) of each gripper sphere at ``pose``."""
    return stencil.sphere_centres(pose)


def _sphere(ax: Any, centre: np.ndarray, radius: float, colour: str | None = "red") -> None:
    u, v = np.mgrid[0:2 * np.pi:16j, 0:np.pi:9j]
    ax.plot_wireframe(centre[0] + radius * np.cos(u) * np.sin(v), centre[1] + radius * np.sin(u) * np.sin(v),
                      centre[2] + radius * np.cos(v), color=colour, linewidth=0.4, alpha=0.7, zorder=8)
