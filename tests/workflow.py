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
