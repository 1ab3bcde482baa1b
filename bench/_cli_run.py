"""One `voxcegar verify` run in its own process (for bench_scale and bench_arm): wall time, peak RSS, JSON report.

Peak memory comes from /usr/bin/time (its child's ru_maxrss: the CLI and any checker it ran, e.g. NuSMV), so
it is this run's own and not the bench's; a run past its limit is killed with its process group."""

from __future__ import annotations

import csv
import json
import os
import platform
import re
import signal
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

VOXCEGAR = str(Path(sys.executable).with_name("voxcegar"))
TIME = "/usr/bin/time"
#: seconds past the CLI's own --timeout before the bench kills the run (loading is inside --timeout too)
GRACE = 60.0


def verify(scenario: Path, *, backend: str, base: int, max_res: int, timeout: float, refine: str = "single",
           extra: list[str] | None = None, prefix: list[str] | None = None) -> dict[str, Any]:
    """Run the CLI once; returns {verdict, wall_s, peak_mb, report (the JSON report or None), note}.

    ``prefix`` replaces the plain `voxcegar` command (e.g. a cProfile wrapper). verdict "timeout" when the
    CLI's own limit or the bench's kill ended it."""
    with tempfile.TemporaryDirectory(prefix="voxcegar-bench-") as d:
        report, tfile = Path(d) / "report.json", Path(d) / "time.txt"
        cmd = [TIME, "-f", "%M %e", "-o", str(tfile), *(prefix or [VOXCEGAR]), "verify", str(scenario),
               "--backend", backend, "--base", str(base), "--max", str(max_res), "--refine", refine,
               "--timeout", str(timeout), "--json", str(report), "--quiet", *(extra or [])]
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                             text=True, start_new_session=True)
        try:
            out, err = p.communicate(timeout=timeout + GRACE)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGTERM)   # a profiled run writes its profile on SIGTERM (bench/_profile.py)
            try:
                p.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.communicate()
            return {"verdict": "timeout", "wall_s": round(timeout + GRACE, 1), "peak_mb": "", "report": None,
                    "note": f"killed after {timeout + GRACE:.0f} s"}
        peak_mb: float | str = ""
        wall: float | str = ""
        if tfile.exists():
            last = tfile.read_text().split("\n")
            nums = [ln for ln in last if ln and ln[0].isdigit()]
            if nums:
                kb, sec = nums[-1].split()
                peak_mb, wall = round(int(kb) / 1024, 1), round(float(sec), 2)
        rep = json.loads(report.read_text()) if report.exists() else None
        if p.returncode not in (0, 1, 2) or rep is None:
            lines = (err or out).strip().splitlines()
            return {"verdict": "error", "wall_s": wall, "peak_mb": peak_mb, "report": rep,
                    "note": f"exit {p.returncode}: {lines[-1] if lines else ''}"[:200]}
        verdict = rep["verdict"]
        reason = rep.get("reason") or ""
        if verdict == "unknown" and "timeout" in reason:
            verdict = "timeout"
        return {"verdict": verdict, "wall_s": wall, "peak_mb": peak_mb, "report": rep, "note": reason[:200]}


def summary(rep: dict[str, Any] | None) -> dict[str, Any]:
    """The columns a bench row takes from a JSON report."""
    if rep is None:
        return {}
    cex = rep.get("counterexample") or {}
    contact = cex.get("contact") or {}
    return {"encoding": rep.get("encoding", ""), "checks": len(rep.get("iterations", [])), "refinements": rep.get("refinements", ""),
            "motion_ref": rep.get("motion_refinements", ""), "poses": rep.get("poses", ""),
            "length": cex.get("length", ""), "contact_pose": contact.get("from_pose", ""),
            "loop_s": round(rep["seconds"], 2) if "seconds" in rep else "",
            "total_s": round(rep["seconds_total"], 2) if "seconds_total" in rep else "",
            "model_size_max": max((it.get("model_size", 0) for it in rep.get("iterations", [])), default="")}


def signature(rep: dict[str, Any] | None) -> tuple | None:
    """What two runs must agree on: verdict, the counterexample's pose sequence, its contact and voxel."""
    if rep is None or rep["verdict"] == "unknown":
        return None
    cex = rep.get("counterexample")
    if cex is None:
        return (rep["verdict"],)
    c = cex.get("contact") or {}
    contact = tuple(c.get(k) if not isinstance(c.get(k), list) else tuple(c[k])
                    for k in ("segment", "from_pose", "to_pose", "fraction", "position", "sphere", "link"))
    voxel = tuple((cex.get("voxel") or {}).get("index") or ())
    return (rep["verdict"], tuple(s["pose"] for s in cex.get("steps", [])), contact, voxel)


def agree(a: dict[str, Any] | None, b: dict[str, Any] | None) -> str:
    """'yes', 'no: what differs', or 'n/a' when either run has no verdict to compare."""
    sa, sb = signature(a), signature(b)
    if sa is None or sb is None:
        return "n/a"
    if sa == sb:
        return "yes"
    what = ["verdict", "poses", "contact", "voxel"]
    return "no: " + ",".join(w for w, x, y in zip(what, sa, sb, strict=False) if x != y)


def per_backend(backends: list[str], run_one: Callable[[str], tuple[dict[str, Any], dict[str, Any] | None]],
                keep: Callable[[dict[str, Any]], None]) -> None:
    """Run ``run_one(backend) -> (row, report)`` for each backend in turn, set each non-explicit row's
    ``agree`` against the explicit run's report (run it first), and ``keep`` every row as it comes."""
    reference = None
    for backend in backends:
        row, rep = run_one(backend)
        if backend == "explicit":
            reference = rep
        else:
            row["agree"] = agree(rep, reference)
        keep(row)


def rewrite_scenario(src: Path, out: Path, lines: dict[str, Callable[[str], str]]) -> Path:
    """``src`` with each line ``key = value`` of ``lines`` replaced by ``lines[key](value)`` (every key must
    occur exactly once), written to ``out``: an example's scenario with absolute paths and bench settings."""
    text = src.read_text()
    for key, new in lines.items():
        text, k = re.subn(rf"(?m)^{key} = (.*)$", lambda m, new=new: new(m.group(1)), text)
        assert k == 1, f"{src.name} has one {key} line"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return out


def path_line(key: str, base: Path) -> Callable[[str], str]:
    """For :func:`rewrite_scenario`: ``key = "<the quoted path, made absolute against base>"``."""
    def line(value: str) -> str:
        path = (base / value.strip('"')).resolve()
        return f'{key} = "{path}"'
    return line


def dump(rep: dict[str, Any] | None, path: Path) -> None:
    """Keep a run's JSON report (outside the repository) for a later look."""
    if rep is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(rep))


def code_version(root: Path) -> str:
    """HEAD's short hash, '+dirty' when core/, backends/ or plugins/ have uncommitted changes (the package is
    installed editable, so a run uses the working tree as it is when it starts)."""
    def git(*a: str) -> str:
        return subprocess.run(["git", "-C", str(root), *a], capture_output=True, text=True).stdout.strip()
    dirty = git("status", "--porcelain", "--untracked-files=no", "--", "core", "backends", "plugins")
    return git("rev-parse", "--short", "HEAD") + ("+dirty" if dirty else "")


@contextmanager
def csv_rows(out: Path, fields: list[str], cols: list[str], root: Path, timeout: float
             ) -> Iterator[tuple[list[dict[str, Any]], Callable[[dict[str, Any]], None]]]:
    """A bench's rows: prints the machine line, yields (rows, keep); ``keep(row)`` appends a row, writes it to
    ``out`` at once (a long bench killed midway keeps what it measured) and prints its ``cols``."""
    from _common import line
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"voxcegar at {code_version(root)}; timeout {timeout:g} s per run", flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    with open(out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()

        def keep(row: dict[str, Any]) -> None:
            rows.append(row)
            w.writerow(row)
            fh.flush()
            print(line(row, cols, cols), flush=True)

        yield rows, keep
