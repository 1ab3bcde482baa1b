"""Shared by the benchmark scripts (run as `python bench/NAME.py`, so this folder is on sys.path)."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from collections.abc import Callable, Iterable

from rich.console import Console
from rich.table import Table


def table(rows: list[dict], title: str, cols: list[str], headers: list[str] | None = None) -> str:
    """``rows`` (dicts) as a text table of the columns ``cols`` (headed by ``headers``, default the keys)."""
    t = Table(title=title, title_justify="left")
    for h in headers or cols:
        t.add_column(h, justify="right", no_wrap=True)
    for r in rows:
        t.add_row(*(str(r.get(c, "")) for c in cols))
    out = io.StringIO()
    Console(file=out, width=400, color_system=None, force_terminal=False).print(t)
    return "\n".join(line.rstrip() for line in out.getvalue().splitlines())


def line(row: dict, cols: list[str], headers: list[str]) -> str:
    """One row as a progress line: ``header value`` pairs, empty values left out."""
    return "  ".join(f"{h} {row[c]}" for c, h in zip(cols, headers, strict=True) if row.get(c, "") != "")


# (series' fixed columns, e.g. table and scenario, its runs [(base, max), ...] in growing order)
Series = tuple[dict, list[tuple[int, int]]]


def write_csv(path: Path, rows: Iterable[dict], fields: list[str]) -> Path:
    """Write ``rows`` (keys beyond ``fields`` ignored) to CSV ``path``, its folder made first; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return path


def run_series(series: Iterable[Series], one: Callable[[dict, int, int], dict],
               stop: Callable[[dict], str | None], out_path: Path, fields: list[str],
               cols: list[str], headers: list[str], title: str) -> list[dict]:
    """Run every point of every series, write each row to CSV ``out_path`` as it comes, print it as
    a line, then the whole table. ``one(head, base, max)`` gives a run's columns; when ``stop(row)``
    gives a reason, the rest of that series is skipped with it (they only grow)."""
    out_path.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    with open(out_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for head, points in series:
            why = None
            for base, mx in points:
                row = {**head, "base": base, "max": mx}
                if why:
                    row.update({"verdict": "skipped", "note": why})
                else:
                    row.update(one(head, base, mx))
                    why = stop(row)
                rows.append(row)
                w.writerow(row)
                fh.flush()
                print(line(row, cols + ["note"], headers + ["note"]), flush=True)
    print(f"\nCSV: {out_path}")
    print(table(rows, title, cols, headers))
    return rows


def paper_series(tables: list[str], quick: bool, extra: tuple[tuple[str, str], ...],
                 extra_bases: tuple[int, ...] | None = None) -> list[tuple[str, str, list]]:
    """(table, scenario file, [(base, max), ...] in growing order) for the paper's tables I and II,
    plus rows at Max 64 and 128 for each (name, scenario) in ``extra`` that ``tables`` names: every
    Base up to Max, or only ``extra_bases`` (0 standing for Max itself, a direct run)."""
    top = 64 if quick else 128
    out = []
    if "I" in tables:
        out.append(("I", "collision.toml", [(r, r) for r in (2, 4, 8, 16, 32, 64, 128) if r <= top]))
    if "II" in tables:
        out.append(("II", "collision.toml", [(b, top) for b in (2, 4, 8, 16, 32, 64) if b < top]))
    for name, scen in extra:
        if name in tables:
            for mx in (64, 128) if not quick else (64,):
                bases = [b or mx for b in extra_bases] if extra_bases else [b for b in (2, 4, 8, 16, 32, 64, 128)
                                                                              if b <= mx]
                out.append((name, scen, [(b, mx) for b in bases]))
    return out
