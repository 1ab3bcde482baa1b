"""JUnit XML for CI (``voxcegar verify ... --junit PATH``): one test case per scenario.

SAFE passes, UNSAFE is a ``<failure>`` (the collision, in the words of the terminal's verdict line), UNKNOWN
and a scenario that could not be verified (bad input, a plugin missing) are an ``<error>``. Names and
messages are data: the XML writer escapes them, and characters XML 1.0 cannot hold are replaced.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

_BAD = re.compile("[^\u0009\u000a\u000d\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _x(text: Any) -> str:
    return _BAD.sub("\ufffd", str(text))


@dataclass
class CaseResult:
    scenario: str                         # the scenario file as given
    code: int                             # the exit code this scenario alone would have
    report: dict[str, Any] | None = None
    error: str | None = None           # the one-line error when there is no report
    seconds: float = 0.0


def to_xml(results: list[CaseResult], suite: str = "voxcegar verify") -> ET.Element:
    from .report import meaning_notes, verdict_text, what_next
    failures = sum(1 for r in results if r.report is not None and r.report["verdict"] == "unsafe")
    errors = sum(1 for r in results if r.report is None or r.report["verdict"] == "unknown")
    total = sum(r.seconds for r in results)
    root = ET.Element("testsuites", {"name": _x(suite), "tests": str(len(results)), "failures": str(failures),
                                     "errors": str(errors), "time": f"{total:.3f}"})
    ts = ET.SubElement(root, "testsuite", {"name": _x(suite), "tests": str(len(results)),
                                           "failures": str(failures), "errors": str(errors), "skipped": "0",
                                           "time": f"{total:.3f}"})
    for r in results:
        name = r.scenario if r.report is None else f"{r.scenario} ({r.report.get('name')})"
        case = ET.SubElement(ts, "testcase", {"classname": "voxcegar.verify", "name": _x(name),
                                              "file": _x(r.scenario), "time": f"{r.seconds:.3f}"})
        if r.report is None:
            el = ET.SubElement(case, "error", {"type": f"exit {r.code}", "message": _x(r.error or "failed")})
            el.text = _x(r.error or "failed")
            continue
        rep = r.report
        line = verdict_text(rep)
        body = "\n".join([line] + [f"note: {n}" for n in meaning_notes(rep)] + [what_next(rep) or ""]).strip()
        if rep["verdict"] == "unsafe":
            el = ET.SubElement(case, "failure", {"type": "UNSAFE", "message": _x(line)})
            el.text = _x(body)
        elif rep["verdict"] == "unknown":
            el = ET.SubElement(case, "error", {"type": "UNKNOWN", "message": _x(line)})
            el.text = _x(body)
        out = ET.SubElement(case, "system-out")
        out.text = _x(body if rep["verdict"] == "safe" else
                      f"{rep.get('backend')}, base {rep.get('base')}, max {rep.get('max')}, "
                      f"{len(rep.get('iterations') or [])} checks")
        for w in rep.get("warnings") or []:
            ET.SubElement(case, "system-err").text = _x(f"warning: {w}")
    return root


def write_junit(results: list[CaseResult], path: str | Path) -> Path:
    root = to_xml(results)
    ET.indent(root)
    path = Path(path)
    path.write_bytes(ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n")
    return path
