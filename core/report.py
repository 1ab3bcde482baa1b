"""The machine-readable report (JSON) and its terminal rendering."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .loop import Outcome, Problem, leaf_dict

REPORT_VERSION = 1


def build_report(problem: Problem, outcome: Outcome, *, scenario: str, backend: str, backend_detail: str,
                 base: int, max_res: int, refine: str, encoding: str, paper_mode: bool) -> dict[str, Any]:
    cex = outcome.counterexample
    cex_d: dict[str, Any] | None = None
    if cex is not None:
        a = outcome.abstraction
        assert a is not None  # the loop always keeps its abstraction in the outcome
        real = outcome.real_voxel
        g = problem.grid
        lo, hi = g.box_of(real) if real is not None else ([0.0] * 3, [0.0] * 3)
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
            "contact": _contact_dict(cex),
        }
        _behaviour(problem, cex, cex_d)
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
        "robot": "arm" if getattr(problem.body, "part_kind", "sphere") == "link" else "gripper",
        "counterexample": cex_d,
        "iterations": [vars(it) for it in outcome.iterations],
        "refinements": outcome.refinements,
        "motion_refinements": outcome.motion_refinements,
        "seconds": round(outcome.seconds, 4),
        "poses": problem.graph.n_poses,
        "poses_refined": outcome.graph.n_poses if outcome.graph is not None else problem.graph.n_poses,
        "notes": problem.notes,
        "warnings": problem.warnings,
        **_blackboard(problem),
    }


def _blackboard(problem: Problem) -> dict[str, Any]:
    """A tree's blackboard: the entries the model keeps as variables (their values), and those enumerated with
    the tree state (docs/behaviour.md, "The blackboard")."""
    compiled = problem.behaviour
    if compiled is None:
        return {}
    return {"blackboard": {"variables": {name: vals for name, vals in compiled.entries.values()},
                           "enumerated": list(compiled.enumerated), "tree_states": compiled.n_states}}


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


def _contact_dict(cex: Any) -> dict[str, Any] | None:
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
            "sphere": c.sphere, **_arm_contact(c)}


def _behaviour(problem: Problem, cex: Any, cex_d: dict[str, Any]) -> None:
    """A tree's counterexample: ``behaviour`` (the leaves' statuses along the run, tick by tick) and, on the
    contact, the motion node that moved the robot, how far it had moved it (a tree's motion starts wherever the
    robot was, not at a fixed segment's start) and the branch in words."""
    compiled = problem.behaviour
    if compiled is None:
        return
    from .behaviour.explain import branch_words, motion_distance
    poses = [int(s["pose"]) for s in cex.steps]
    cex_d["behaviour"] = compiled.behaviour_of(poses, cex.values)
    k_d = cex_d.get("contact")
    if k_d is None:
        return
    k = min(cex.contact.step, len(cex.steps) - 1)
    seg = str(cex.steps[k]["segment"])
    events = compiled.behaviour_of(poses[: k + 1])
    # segment names are "<motion node path>(<port>=<target>)"
    motion = next((e["node"] for e in reversed(events) if seg.startswith(e["node"] + "(")), None)
    d, j = motion_distance(cex.steps, k, k_d["position"])
    k_d.update(motion=motion, motion_distance=round(d, 6), motion_from_pose=cex.steps[j]["pose"])
    if motion is not None and problem.behaviour_tree is not None:
        target = seg[len(motion) + 1:-1] if seg.endswith(")") else None
        k_d["branch"] = branch_words(events, problem.behaviour_tree, motion, target)


def _arm_contact(c: Any) -> dict[str, Any]:
    """An arm's contact also names the link (or payload) and gives the joint values there."""
    if c.part is None:
        return {}
    return {"link": c.part, "joints": [round(float(v), 9) for v in c.config] if c.config is not None else None}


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
    for n in meaning_notes(report):  # once, before the verdict: they change what it means
        console.print(f"note: {escape(n)}", soft_wrap=True)
    v = report["verdict"]
    colour = {"safe": "green", "unsafe": "red"}.get(v, "yellow")
    head, _, rest = verdict_text(report).partition(":")
    console.print(f"[bold {colour}]{escape(head)}[/]:{escape(rest)}", soft_wrap=True)
    if v == "safe":
        console.print("  " + (f"no sphere comes within the clearance of {_m(report['clearance'])} of the cell"
                              if report.get("clearance") else
                              f"the {'arm' if report.get('robot') == 'arm' else 'gripper'} touches nothing")
                      + " along every branch of the motion", soft_wrap=True)
        console.print(f"  after {len(report['iterations'])} checks, {report['refinements']} voxel and "
                      f"{report.get('motion_refinements', 0)} motion refinements, {report['seconds']:.2f} s")
    elif v == "unsafe":
        c = report["counterexample"]
        vox = c["voxel"]
        k = c.get("contact")
        if k is not None:
            where = (f"{k['fraction'] * 100:.0f} % of the way from pose {k['from_pose']} to {k['to_pose']}"
                     if k["from_pose"] != k["to_pose"] else f"at pose {k['to_pose']}")
            console.print(f"  global pose ids (as in --json): {where}; run of length {c['length']} (violating step "
                          f"{c['violating_step']}) ends at pose {c['pose']} at {c['position']} m")
        else:
            console.print(f"  run of length {c['length']} (violating step {c['violating_step']}), ends at pose "
                          f"{c['pose']} of segment {escape(repr(c['segment']))} at {c['position']} m")
        if vox["index"] is not None:
            console.print(f"  voxel {tuple(vox['index'])} at Max-resolution {vox['resolution']}, "
                          f"box {vox['box'][0]} .. {vox['box'][1]} m")
        console.print(f"  found after {len(report['iterations'])} checks, {report['refinements']} voxel and "
                      f"{report.get('motion_refinements', 0)} motion refinements, {report['seconds']:.2f} s")
    tip = what_next(report)
    if tip:
        console.print(escape(tip), soft_wrap=True)


def locate_on_segment(graph: Any, refined: Any, contact: dict[str, Any]) -> dict[str, Any]:
    """Where a contact is along its segment, in the words of the scenario: metres from the segment's start and
    the segment's own pose numbers (1-based, as sampled from the file; motion refinement's new poses lie between).

    graph : the problem's pose graph (poses as sampled); refined : the loop's graph (``outcome.graph``), which
    knows the ids ``contact`` names. Returns ``{segment_distance, segment_pose: [i, j], segment_poses}``: the
    contact lies on the sampled step from the segment's pose i to pose j (i == j: at that pose).
    """
    import numpy as np
    if "motion_distance" in contact:  # a behaviour tree's: located along the run (report._behaviour)
        return {}
    refined = refined if refined is not None else graph
    n0 = graph.n_poses
    s = graph.segment_names.index(contact["segment"])
    ids = np.flatnonzero(graph.segment_of == s)  # the segment's sampled poses, in order along it
    pts = graph.positions[ids]
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    where = {int(p): i for i, p in enumerate(ids)}
    to = int(contact["to_pose"])
    seen = set()
    while to >= n0 and to not in seen:  # a pose motion refinement added: its chain ends at a sampled pose
        seen.add(to)
        to = int(refined.successors[to][0])
    pos = np.asarray(contact["position"], dtype=float)
    j = where.get(to)
    if j is None:  # cannot happen for a contact the loop reports; say only what is certain
        return {"segment_distance": None, "segment_pose": None, "segment_poses": len(ids)}
    if contact["from_pose"] == contact["to_pose"] or j == 0:
        i = j
    else:
        i = j - 1
    along = float(cum[i] + np.linalg.norm(pos - pts[i])) if i != j else float(cum[j])
    if i != j and np.linalg.norm(pos - pts[j]) <= 1e-9:
        i = j
    return {"segment_distance": round(along, 6), "segment_pose": [i + 1, j + 1], "segment_poses": len(ids)}


def _m(v: float) -> str:
    return f"{v:.3g} m" if abs(v) >= 0.1 else f"{v * 1000:.3g} mm"


def verdict_text(report: dict[str, Any]) -> str:
    """The verdict in one line, first, in the words of the cell: what touches what, where along which segment."""
    v = report["verdict"]
    if v == "safe":
        return f"SAFE (proof: {report['proof']})"  # the --quiet line scripts match: kept as it was
    if v == "unknown":
        return f"UNKNOWN: {report['reason']}"
    c = report["counterexample"]
    k = c.get("contact")
    if k is None:  # paper mode at Max: the hit voxel without an exact contact point
        return (f"UNSAFE: the gripper hits the SOLID voxel {tuple(c['voxel']['index'])} at pose {c['pose']} of "
                f"segment {c['segment']!r}, at {c['position']} m")
    who = (f"link {k['link']!r}" if k.get("link") else
           "the gripper" if report.get("spheres", 1) in (1, None) else f"the gripper's sphere {k['sphere']}")
    obstacle = repr(k["obstacle"]) if k.get("obstacle") else "the cell"
    verb = (f"comes within the clearance of {_m(report['clearance'])} of {obstacle}" if report.get("clearance")
            else f"touches {obstacle}")
    if k.get("branch"):  # a behaviour tree: the branch that ran the motion, and how far it had moved
        return (f"UNSAFE: {k['branch']}; {k['motion_distance']:.3g} m along it {who} {verb}, at "
                f"[{', '.join(f'{x:.3f}' for x in k['position'])}] m, {_depth(k)}")
    if "motion_distance" in k and k.get("motion") is None:  # a tree's robot before any motion: the start pose
        return (f"UNSAFE: {who} {verb} at the start pose, at [{', '.join(f'{x:.3f}' for x in k['position'])}] m, "
                f"{_depth(k)}")
    where = f"segment {k['segment']!r}"
    if k.get("segment_distance") is not None:
        i, j = k["segment_pose"]
        at = f"pose {i} of {k['segment_poses']}" if i == j else f"between poses {i} and {j} of {k['segment_poses']}"
        where += f", {k['segment_distance']:.3g} m along it ({at})"
    return (f"UNSAFE: {who} {verb}: first contact on {where}, at "
            f"[{', '.join(f'{x:.3f}' for x in k['position'])}] m, {_depth(k)}")


def _depth(k: dict[str, Any]) -> str:
    # the depth is the contact step's deepest, not at the first contact point (there it is 0 by definition)
    return (f"this step goes {_m(-k['distance'])} into it" if k["distance"] < 0 else
            f"this step comes within {_m(k['distance'])} of it" if k["distance"] > 0 else "touching")


def what_next(report: dict[str, Any]) -> str | None:
    """One line of advice on UNSAFE and UNKNOWN (None on SAFE)."""
    v = report["verdict"]
    if v == "unsafe":
        k = (report["counterexample"] or {}).get("contact") or {}
        seg = k.get("segment") or report["counterexample"]["segment"]
        if "motion_distance" in k and not k.get("motion"):  # a behaviour tree, at its start pose
            return ("what next: look at the contact in 3D (--report report.html), then move the start target "
                    "([behaviour] start) away from the obstacle, and verify again")
        if k.get("motion"):  # a behaviour tree
            return (f"what next: look at the contact in 3D (--report report.html), then move the target of "
                    f"{k['motion'].rsplit('/', 1)[-1]!r} ({seg[len(k['motion']) + 1:-1]}) or the pose its motion "
                    "starts from away from the obstacle (or change the branch), and verify again")
        tip = (f"what next: look at the contact in 3D (--report report.html), then move segment {seg!r} away from "
               f"the obstacle (a waypoint around or above it)"
               + (" or lower the clearance" if report.get("clearance") else "") + ", and verify again")
        if report.get("backend") == "nuxmv":
            tip += "; use --backend explicit for a shortest trace"
        return tip
    if v != "unknown":
        return None
    why = str(report.get("reason") or "")
    if why.startswith("timeout"):
        return ("what next: give it more time (--timeout), start finer (--base) or check a coarser grid first "
                "(--max); --backend explicit is the fastest on small motions")
    if "state limit" in why or "depth" in why:
        return "what next: raise the limit (-o state_limit=N, see `voxcegar plugins`) or reduce the motion (motion.step)"
    if "within" in why and "contact" in why:
        return ("what next: the motion passes closer than the motion tolerance: declare a clearance "
                "([robot] clearance) to decide it, or move the path away")
    if "motion refinement would need" in why:
        return "what next: increase motion.step or declare a clearance ([robot] clearance)"
    return "what next: rerun with --backend explicit, or --debug to see more"


def meaning_notes(report: dict[str, Any]) -> list[str]:
    """The notes that change what the verdict means (pooling, padding, inflation, exact rows, motion refinement)."""
    out = list(report.get("notes") or [])
    if report.get("motion_refinements"):
        out.append(f"the motion was resampled {report['motion_refinements']} time(s) to settle near misses: "
                   f"{report['poses']} poses sampled, {report['poses_refined']} after refinement (new poses "
                   f"have new ids)")
    return out
