"""Sweeps: the workflow for every (Base <= Max) pair, like the paper's tables III-V.

A *cell* is one run of the refinement loop: scenario, backend, strategy, Base, Max. Every
cell runs in its own process (``python -I -m voxcegar.core.sweep --cell JSON``), so that a
cell that overruns its time limit can be killed without harming the others, and its
memory is its own. The loop gets ``timeout`` seconds (it ends UNKNOWN "timeout after"
when reached); a process that has not answered ``timeout + grace`` seconds after it
started is killed. Both show as status ``timeout``, and the sweep goes on. The child runs in
Python's isolated mode (``-I``): neither the working directory nor ``PYTHON*`` variables nor the
user site reach its ``sys.path``, so a ``tomllib.py`` lying in the current folder is not imported;
voxcegar must therefore be installed in the interpreter's environment (a venv, editable or not).

Cells run on a local pool of ``jobs`` worker threads, each waiting for its cell's
process, or, with ``scheduler=ADDRESS``, as tasks on a Dask distributed cluster (the
``dask`` extra). Every Dask worker needs voxcegar installed and the scenario and grid
files at the same paths (a shared file system), because a task names the file.

Results: a list of rows (dicts, the CSV columns in :data:`COLUMNS`), rendered as one
rich table per (backend, strategy), as CSV, and as a heatmap PNG. Names (the scenario's, its file's,
plugin names) are data: they reach rich as ``Text`` (no markup, no emoji codes) and matplotlib without
mathtext or TeX (:data:`PLAIN`).
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any
from collections.abc import Callable, Iterable

from .errors import VoxcegarError
from .figure import PLAIN, display_name  # names as data in matplotlib: no mathtext, no TeX, one line

COLUMNS = ["scenario", "backend", "refine", "encoding", "base", "max", "status", "verdict", "seconds", "checks",
           "refinements", "length", "pose", "wall_s", "reason"]
STATUS_MARK = {"safe": "S", "unsafe": "U", "unknown": "?", "timeout": "T", "error": "E"}
CAPTION = "time (checker runs) verdict: U unsafe, S safe, ? unknown"
DEFAULT_GRACE = 30.0  # seconds a cell's process may take beyond its loop time limit (start-up, loading, a late backend)


class SweepError(VoxcegarError, ValueError):
    """A sweep cannot start: a bad option value (``kind="input"``) or a missing extra or scheduler (``"plugin"``)."""

    def __init__(self, message: str, kind: str = "input") -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class Cell:
    scenario: str           # path of the scenario file (absolute, so that a worker elsewhere finds it)
    backend: str
    refine: str
    base: int
    max: int
    timeout: float          # seconds for the refinement loop
    encoding: str | None = None  # None: the backend's preferred encoding
    paper_mode: bool = False


def cells_for(scenario: str | Path, bases: Iterable[int], maxes: Iterable[int], backends: Iterable[str],
              refines: Iterable[str], timeout: float, encoding: str | None = None,
              paper_mode: bool = False) -> list[Cell]:
    """Every valid (base <= max) cell, per backend and strategy, largest Max first (the long runs start early)."""
    path = str(Path(scenario).resolve())
    bases, maxes = sorted(set(bases)), sorted(set(maxes), reverse=True)
    return [Cell(path, b, r, base, m, float(timeout), encoding, paper_mode)
            for b in backends for r in refines for m in maxes for base in bases if base <= m]


# ------------------------------------------------------------------ one cell

def run_cell(cell: Cell | dict) -> dict[str, Any]:
    """Run one cell in this process and return its row (see :data:`COLUMNS`)."""
    from . import plugins
    from .loop import load_problem, run

    c = cell if isinstance(cell, Cell) else Cell(**cell)
    t0 = time.perf_counter()
    problem = load_problem(c.scenario, c.max)
    cls = plugins.get_backend(c.backend)
    from .cli import default_encoding
    enc = plugins.get_encoding(c.encoding or default_encoding(problem, cls))()
    out = run(problem, cls(), plugins.get_refiner(c.refine)(), enc, c.base, paper_mode=c.paper_mode,
              timeout=c.timeout)
    cex = out.counterexample
    verdict = out.verdict.value
    status = "timeout" if verdict == "unknown" and "timeout" in (out.reason or "") else verdict
    return _row(c, status=status, verdict=verdict, seconds=round(out.seconds, 3), checks=len(out.iterations),
                refinements=out.refinements, length=cex.length if cex else "", pose=cex.pose if cex else "",
                wall_s=round(time.perf_counter() - t0, 3), reason=out.reason or "", encoding=enc.name)


def _row(c: Cell, **kw: Any) -> dict[str, Any]:
    row: dict[str, Any] = {k: "" for k in COLUMNS}
    row.update(scenario=Path(c.scenario).name, backend=c.backend, refine=c.refine, encoding=c.encoding or "",
               base=c.base, max=c.max)
    row.update(kw)
    return row


def run_cell_isolated(cell: Cell | dict, grace: float = DEFAULT_GRACE) -> dict[str, Any]:
    """Run one cell in a fresh Python process; kill its process group after ``timeout + grace`` seconds."""
    c = cell if isinstance(cell, Cell) else Cell(**cell)
    # -I: isolated mode; the working directory is not put first on sys.path (nor PYTHONPATH, nor user site)
    cmd = [sys.executable, "-I", "-m", "voxcegar.core.sweep", "--cell", json.dumps(asdict(c))]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            text=True, start_new_session=True)  # its own group: a checker it started dies too
    try:
        stdout, stderr = proc.communicate(timeout=c.timeout + grace)
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        proc.communicate()
        return _row(c, status="timeout", verdict="unknown", wall_s=round(time.perf_counter() - t0, 3),
                    reason=f"killed: no answer within {c.timeout:g} s + {grace:g} s grace")
    wall = round(time.perf_counter() - t0, 3)
    lines = stdout.strip().splitlines()
    if proc.returncode == 0 and lines:
        try:
            row = json.loads(lines[-1])
            row["wall_s"] = wall
            return row
        except json.JSONDecodeError:
            pass
    last = (stderr.strip().splitlines() or [f"exit code {proc.returncode}"])[-1]
    if "No module named 'voxcegar" in last:
        last += (f" (the cell runs {sys.executable} -I, which sees only that interpreter's own site-packages: "
                 "install voxcegar there)")
    return _row(c, status="error", verdict="unknown", wall_s=wall, reason=last[:300])


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        proc.kill()


# ------------------------------------------------------------------ many cells

def run_sweep(cells: list[Cell], *, jobs: int = 1, scheduler: str | None = None, grace: float = DEFAULT_GRACE,
              progress: Callable[[int, int, dict], None] | None = None,
              connect_timeout: float = 30.0) -> list[dict[str, Any]]:
    """Run every cell (each in its own process) and return the rows in the order of ``cells``.

    ``jobs``: cells at a time on the local pool. ``scheduler``: a Dask scheduler address instead.
    ``progress(done, total, row)`` is called as each cell finishes. ``connect_timeout``: seconds to reach
    the scheduler.
    """
    if jobs < 1:
        raise SweepError(f"--jobs = {jobs}: must be at least 1")
    say = progress or (lambda *_: None)
    rows: list[dict[str, Any] | None] = [None] * len(cells)
    if scheduler:
        _run_dask(cells, scheduler, grace, rows, say, connect_timeout)
    else:
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            futs = {pool.submit(run_cell_isolated, c, grace): i for i, c in enumerate(cells)}
            for n, f in enumerate(as_completed(futs), 1):
                row = rows[futs[f]] = f.result()
                say(n, len(cells), row)
    return [r for r in rows if r is not None]


def _run_dask(cells: list[Cell], address: str, grace: float, rows: list, say: Callable, connect_timeout: float) -> None:
    try:
        from distributed import Client, as_completed as dask_completed
    except ImportError:
        raise SweepError("--scheduler needs the dask extra: pip install 'voxcegar[dask]' "
                         "(dask[distributed] is not installed)", kind="plugin") from None
    try:
        client = Client(address, timeout=connect_timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(f"--scheduler {address}: cannot connect to a Dask scheduler: {exc}", kind="plugin") from None
    try:
        futs = {client.submit(run_cell_isolated, asdict(c), grace, pure=False,
                              key=f"voxcegar-{c.backend}-{c.refine}-b{c.base}-m{c.max}-{i}-{time.time_ns()}"): i
                for i, c in enumerate(cells)}
        for n, f in enumerate(dask_completed(list(futs)), 1):
            i = futs[f]
            try:
                rows[i] = f.result()
            except Exception as exc:  # the task itself failed on the worker
                rows[i] = _row(cells[i], status="error", verdict="unknown", reason=f"dask task failed: {exc}"[:300])
            say(n, len(cells), rows[i])
    finally:
        client.close()


# ------------------------------------------------------------------ output

def fmt_seconds(s: Any) -> str:
    """The paper's style: 0.42 s, 12.4 s, ~2.7 min, ~5.3 h, ~8.4 d."""
    if s in ("", None):
        return ""
    s = float(s)
    if s < 10:
        return f"{s:.2f} s"
    if s < 60:
        return f"{s:.1f} s"
    if s < 3600:
        return f"~{s / 60:.1f} min"
    if s < 86400:
        return f"~{s / 3600:.1f} h"
    return f"~{s / 86400:.1f} d"


def cell_text(row: dict | None) -> str:
    if row is None:
        return "-"
    if row["status"] == "timeout":
        return "timeout"
    if row["status"] == "error":
        return "error"
    return f"{fmt_seconds(row['seconds'])} ({row['checks']}) {STATUS_MARK.get(row['status'], '?')}"


def groups(rows: list[dict]) -> dict[tuple[str, str], dict[tuple[int, int], dict]]:
    """(backend, refine) -> {(max, base): row}, in first-seen order."""
    out: dict[tuple[str, str], dict[tuple[int, int], dict]] = {}
    for r in rows:
        out.setdefault((r["backend"], r["refine"]), {})[(int(r["max"]), int(r["base"]))] = r
    return out


def axes(rows: list[dict]) -> tuple[list[int], list[int]]:
    """(maxes ascending, bases ascending) present in ``rows``."""
    return sorted({int(r["max"]) for r in rows}), sorted({int(r["base"]) for r in rows})


def tables(rows: list[dict], title: str) -> list[Any]:
    """One rich Table per (backend, strategy): rows Max, columns Base, like the paper's tables III-V.

    Every text is a rich ``Text``: a name with ``[/]`` or ``:smile:`` is printed as it is."""
    from rich.table import Table
    from rich.text import Text

    maxes, bases = axes(rows)
    out = []
    for (backend, refine), cells in groups(rows).items():
        head = f"{title}: {backend}, refine {refine}"
        t = Table(title=Text(head), caption=Text(CAPTION),
                  min_width=min(max(len(head), len(CAPTION)) + 2, 200))
        t.add_column(Text("Max \\ Base"), justify="right")
        for b in bases:
            t.add_column(Text(str(b)), justify="right")
        for m in maxes:
            t.add_row(Text(str(m)), *(Text(cell_text(cells.get((m, b)))) for b in bases))
        out.append(t)
    return out


def check_output(folder: str | Path, files: Iterable[str]) -> Path:
    """Refuse an output folder the sweep could not write, before any work (``SweepError``, exit 3):
    a path through a file, an existing non-folder, a folder without write permission, or a target file
    name taken by a folder. Creates nothing."""
    out = Path(folder)
    flag = f"--output {folder}"
    probe = out.absolute()
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise SweepError(f"command line: {flag}: {probe} is not a folder" if probe != out.absolute()
                         else f"command line: {flag}: exists and is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise SweepError(f"command line: {flag}: cannot write in {probe}")
    for name in files:
        if (out / name).is_dir():
            raise SweepError(f"command line: {flag}: {out / name} is a folder")
    return out


def write_csv(rows: list[dict], path: str | Path) -> Path:
    path = Path(path)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(sorted(rows, key=lambda r: (r["backend"], r["refine"], int(r["max"]), int(r["base"]))))
    return path


PANEL_INCHES = (5.5, 4.5)
DPI = 100


def write_heatmap(rows: list[dict], path: str | Path, title: str) -> Path:
    """One heatmap panel per (backend, strategy): log10 of the loop time per (Max, Base); text: time,
    checker runs and verdict; grey: base above max; hatched black: timeout or error.
    The image is PANEL_INCHES * DPI pixels per panel, side by side."""
    import numpy as np
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    maxes, bases = axes(rows)
    gs = groups(rows)
    secs = [float(r["seconds"]) for r in rows if r["status"] not in ("timeout", "error") and r["seconds"] != ""]
    lo, hi = max(min(secs, default=0.01), 1e-3), max(max(secs, default=1.0), 1e-2)
    if hi <= lo:
        hi = lo * 10
    fig = Figure(figsize=(PANEL_INCHES[0] * len(gs), PANEL_INCHES[1]), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    fig.suptitle(display_name(title, 160), fontsize=11, **PLAIN)
    for k, ((backend, refine), cells) in enumerate(gs.items()):
        ax = fig.add_subplot(1, len(gs), k + 1)
        val = np.full((len(maxes), len(bases)), np.nan)
        for i, m in enumerate(maxes):
            for j, b in enumerate(bases):
                r = cells.get((m, b))
                if r is not None and r["status"] not in ("timeout", "error") and r["seconds"] != "":
                    val[i, j] = max(float(r["seconds"]), lo)
        ax.set_facecolor("#d9d9d9")
        im = ax.imshow(np.ma.masked_invalid(val), origin="lower", cmap="viridis", norm=LogNorm(lo, hi),
                       aspect="auto")
        for i, m in enumerate(maxes):
            for j, b in enumerate(bases):
                r = cells.get((m, b))
                if r is None:
                    continue
                if r["status"] in ("timeout", "error"):
                    ax.add_patch(_hatch(j, i))
                    ax.text(j, i, "T/O" if r["status"] == "timeout" else "err", ha="center", va="center",
                            color="white", fontsize=7, fontweight="bold")
                    continue
                dark = math.log(val[i, j] / lo) < 0.6 * math.log(hi / lo)
                ax.text(j, i, f"{fmt_seconds(r['seconds'])}\n{r['checks']} run{'s' * (int(r['checks']) != 1)} "
                        f"{STATUS_MARK.get(r['status'], '?')}",
                        ha="center", va="center", fontsize=6.5, color="white" if dark else "black")
        ax.set_xticks(range(len(bases)), [str(b) for b in bases])
        ax.set_yticks(range(len(maxes)), [str(m) for m in maxes])
        ax.set_xlabel("Base-resolution")
        ax.set_ylabel("Max-resolution")
        ax.set_title(display_name(f"{backend}, refine {refine}", 60), fontsize=9, **PLAIN)
        fig.colorbar(im, ax=ax, label="loop time, s (log scale)", shrink=0.9)
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    return path


def _hatch(j: int, i: int) -> Any:
    from matplotlib.patches import Rectangle
    return Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor="black", edgecolor="white", hatch="//", linewidth=0)


def _main(argv: list[str] | None = None) -> int:
    """``python -m voxcegar.core.sweep --cell JSON``: run one cell, print its row as the last line (JSON)."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m voxcegar.core.sweep")
    ap.add_argument("--cell", required=True, help="the cell as JSON (fields of voxcegar.core.sweep.Cell)")
    args = ap.parse_args(argv)
    row = run_cell(json.loads(args.cell))
    print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(_main())
