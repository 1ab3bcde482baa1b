"""The machine-readable report (JSON) and its terminal rendering."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

from .loop import Outcome, Problem, leaf_dict

REPORT_VERSION = 1


def build_report(problem: Problem, outcome: Outcome, *, scenario: str, backend: str, backend_detail: str,
                 base: int, max_res: int, refine: str, encoding: str, paper_mode: bool) -> dict[str, Any]:
    cex = outcome.counterexample
    cex_d: Optional[dict[str, Any]] = None
    if cex is not None:
        a = outcome.abstraction
        real = outcome.real_voxel
        g = problem.grid
        lo, hi = g.box_of(real) if real is not None else (None, None)
        last = cex.steps[-1]
        cex_d = {
            "length": cex.length,
            "violating_step": cex.length - 1,
            "pose": last["pose"], "segment": last["segment"], "position": last["position"],
            "steps": cex.steps,
            "voxel": {"resolution": g.resolution, "index": list(real) if real else None,
                      "box": [[round(v, 6) for v in lo], [round(v, 6) for v in hi]] if real else None},
            "hit_leaf": leaf_dict(a, cex.leaf),
            "probe_voxel": list(cex.probe_voxel),
            "sphere": cex.sphere,
            "contact": _contact_dict(outcome, cex),
        }
    return {
        "report_version": REPORT_VERSION,
        "scenario": scenario,
        "name": problem.name,
        "verdict": outcome.verdict.value,
        "proof": outcome.proof,
        "reason": outcome.reason,
        "backend": backend,
        "backend_detail": backend_detail,
        "base": base,
        "max": max_res,
        "refine": refine,
        "encoding": encoding,
        "paper_mode": paper_mode,
        "clearance": problem.clearance,
        "spheres": problem.stencil.n_spheres,
        "counterexample": cex_d,
        "iterations": [vars(it) for it in outcome.iterations],
        "refinements": outcome.refinements,
        "motion_refinements": outcome.motion_refinements,
        "seconds": round(outcome.seconds, 4),
        "poses": problem.graph.n_poses,
        "poses_refined": outcome.graph.n_poses if outcome.graph is not None else problem.graph.n_poses,
        "notes": problem.notes,
        "warnings": problem.warnings,
    }


def unknown_report(*, name: str, scenario: str, reason: str, backend: str, backend_detail: str, base: int,
                   max_res: int, refine: str, encoding: str, paper_mode: bool, clearance: float,
                   notes: list[str], warnings: list[str]) -> dict[str, Any]:
    """The report of a run that ended before its first check (a timeout while preparing)."""
    return {"report_version": REPORT_VERSION, "scenario": scenario, "name": name, "verdict": "unknown",
            "proof": None, "reason": reason, "backend": backend, "backend_detail": backend_detail, "base": base,
            "max": max_res, "refine": refine, "encoding": encoding, "paper_mode": paper_mode,
            "clearance": clearance, "spheres": None, "counterexample": None, "iterations": [], "refinements": 0,
            "motion_refinements": 0, "seconds": 0.0, "poses": None, "poses_refined": None, "notes": notes,
            "warnings": warnings}


def _contact_dict(outcome: Outcome, cex: Any) -> Optional[dict[str, Any]]:
    """Where the first contact is: the sphere centre, how far along the step, how deep."""
    c = cex.contact
    if c is None:
        return None
    steps = cex.steps
    k = min(c.step, len(steps) - 1)
    return {"position": [round(float(v), 6) for v in c.position], "segment": steps[k]["segment"],
            "fraction": round(float(c.fraction), 6),
            "from_pose": steps[k - 1]["pose"] if k > 0 else steps[k]["pose"], "to_pose": steps[k]["pose"],
            "penetration": round(max(0.0, float(c.penetration)), 9), "distance": round(float(c.distance), 9),
            "sphere": c.sphere}


def write_json(report: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(report, indent=2, default=_jsonable) + "\n")


def _jsonable(x: Any) -> Any:
    if hasattr(x, "tolist"):
        return x.tolist()
    if hasattr(x, "item"):
        return x.item()
    return str(x)


def render(report: dict[str, Any], console: Any) -> None:
    """Iterations table and verdict, for a person at a terminal (rich Console)."""
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    t = Table(title=f"{escape(report['name'])}: {report['backend']}, base {report['base']}, max {report['max']}, "
                    f"refine {report['refine']}, encoding {report['encoding']}", box=box.SIMPLE_HEAD,
              pad_edge=False, collapse_padding=True)
    for col in ("#", "leaves", "listed", "seconds", "result", "length", "pose", "hit res:index", "split", "motion"):
        hit_col = col.startswith("hit")
        # on a narrow terminal only the hit column folds; the numbers keep their full width
        t.add_column(col, justify="left" if col == "result" or hit_col else "right", no_wrap=not hit_col,
                     min_width=13 if hit_col else max(len(col), 6 if col == "result" else 1),
                     overflow="fold" if hit_col else "ellipsis")
    for it in report["iterations"]:
        hit = it["hit"]
        t.add_row(str(it["index"]), str(it["leaves"]), str(it["leaves_in_model"]), f"{it['seconds']:.3f}",
                  it["verdict"], str(it["length"] or ""), "" if it["pose"] is None else str(it["pose"]),
                  f"{hit['resolution']}:{','.join(map(str, hit['index']))}" if hit else "",
                  str(len(it["refined"]) or ""), str(len(it.get("motion", [])) or ""))
    console.print(t)
    v = report["verdict"]
    if v == "safe":
        console.print(f"[bold green]SAFE[/] (proof: {report['proof']}) after {len(report['iterations'])} checks, "
                      f"{report['refinements']} voxel and {report.get('motion_refinements', 0)} motion refinements, "
                      f"{report['seconds']:.2f} s")
    elif v == "unsafe":
        c = report["counterexample"]
        vox = c["voxel"]
        k = c.get("contact")
        what = "closer than the clearance" if report.get("clearance") else "first contact"
        if k is not None:
            where = (f"{k['fraction'] * 100:.0f} % of the way from pose {k['from_pose']} to {k['to_pose']}"
                     if k["from_pose"] != k["to_pose"] else f"at pose {k['to_pose']}")
            depth = (f"{-k['distance'] * 1000:.3g} mm deep" if k["distance"] < 0 else
                     f"{k['distance'] * 1000:.3g} mm from the voxel" if k["distance"] > 0 else "touching")
            console.print(f"[bold red]UNSAFE[/]: {what} on segment {escape(repr(k['segment']))}, {where}, "
                          f"at {[round(v, 4) for v in k['position']]} m, {depth}"
                          + (f" (sphere {k['sphere']})" if report.get("spheres", 1) != 1 else ""))
        console.print(f"  run of length {c['length']} (violating step {c['violating_step']}), ends at pose "
                      f"{c['pose']} of segment {escape(repr(c['segment']))} at {c['position']} m")
        if vox["index"] is not None:
            console.print(f"  voxel {tuple(vox['index'])} at Max-resolution {vox['resolution']}, "
                          f"box {vox['box'][0]} .. {vox['box'][1]} m")
        console.print(f"  found after {len(report['iterations'])} checks, {report['refinements']} voxel and "
                      f"{report.get('motion_refinements', 0)} motion refinements, {report['seconds']:.2f} s")
    else:
        console.print(f"[bold yellow]UNKNOWN[/]: {escape(str(report['reason']))}")
