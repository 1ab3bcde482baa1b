"""Shared by the benchmark scripts (run as `python bench/NAME.py`, so this folder is on sys.path)."""

from __future__ import annotations


def table(rows: list[dict], title: str, cols: list[str]) -> str:
    """A plain-text table of ``rows`` (dicts) in the columns ``cols``."""
    widths = [max(len(c), *(len(str(r.get(c, ""))) for r in rows)) for c in cols]
    out = [title, " | ".join(c.ljust(w) for c, w in zip(cols, widths)), "-+-".join("-" * w for w in widths)]
    out += [" | ".join(str(r.get(c, "")).ljust(w) for c, w in zip(cols, widths)) for r in rows]
    return "\n".join(out)


def paper_series(tables: list[str], quick: bool, extra: tuple[tuple[str, str], ...],
                 extra_bases: "tuple[int, ...] | None" = None) -> list[tuple[str, str, list]]:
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
