"""Run the workflow in-process on a scenario (shared by the example and plugin tests)."""

from __future__ import annotations

from voxcegar.core import plugins
from voxcegar.core.loop import Outcome, run, load_problem

_grids: dict = {}


def problem_for(path, max_res):
    key = (str(path), max_res)
    if key not in _grids:
        _grids[key] = load_problem(path, max_res)
    return _grids[key]


def verify(path, *, base, max_res, backend="explicit", refine="single", encoding=None,
           paper_mode=False, backend_obj=None, refiner_obj=None, **opts) -> Outcome:
    problem = problem_for(path, max_res)
    b = backend_obj or plugins.get_backend(backend)(**opts)
    r = refiner_obj or plugins.get_refiner(refine)()
    enc = plugins.get_encoding(encoding or type(b).preferred_encoding)()
    return run(problem, b, r, enc, base, paper_mode=paper_mode)


# one obstacle block in a 1.6 m cell; the gripper drives straight into it (scenario text, dedent it)
WALL = """
    name = "straight into a block"
    [environment]
    boxes = [{min = [0.85, 0.85, 0.85], max = [1.6, 1.6, 1.6], name = "block"}]  # SOLID at Max 16 from 0.8: one leaf at Base 2
    bounds = {min = [0.0, 0.0, 0.0], size = 1.6}
    resolution = 16
    [robot]
    radius = 0.04
    [motion]
    step = 0.02
    [[motion.segment]]
    name = "in"
    waypoints = [[0.2, 0.2, 0.2], [1.2, 1.2, 1.2]]
"""
