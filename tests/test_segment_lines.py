"""PoseGraph.segment_lines: what the 3D report and the figure draw is exactly the graph's steps."""

from __future__ import annotations

import numpy as np

from voxcegar.core.motion import build_pose_graph


def _pieces(line: np.ndarray) -> list[np.ndarray]:
    cut = np.flatnonzero(np.isnan(line[:, 0]))
    parts = [p[~np.isnan(p[:, 0])] for p in np.split(line, cut)]
    return [p for p in parts if len(p)]


def _steps_drawn(graph) -> set[tuple[tuple[float, ...], tuple[float, ...]]]:
    out = set()
    for line in graph.segment_lines():
        for piece in _pieces(line):
            out |= {(tuple(a), tuple(b)) for a, b in zip(piece[:-1], piece[1:], strict=True)}
    return out


def test_every_step_is_drawn_once_and_nothing_else():
    segs = [("a", np.array([[0.0, 0, 0], [0.1, 0, 0]])), ("b", np.array([[0.1, 0, 0], [0.1, 0.1, 0]])),
            ("c", np.array([[0.1, 0, 0], [0.1, -0.1, 0]]))]
    g = build_pose_graph(segs, "a", {"a": ["b", "c"], "b": [], "c": []}, 0.03)
    g.resample({e: 3 for e in g.edges()[:2]})  # refined poses are new ids, out of chain order
    want = {(tuple(g.positions[p]), tuple(g.positions[q])) for p, q in g.edges()}
    assert _steps_drawn(g) == want
    # a's refined steps still make one line; b and c each leave from a's end (their first waypoint repeats it)
    lines = g.segment_lines()
    assert len(_pieces(lines[0])) == 1
    assert np.allclose(lines[1][0], [0.1, 0, 0]) and np.allclose(lines[2][0], [0.1, 0, 0])
