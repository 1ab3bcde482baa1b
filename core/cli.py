"""Command line: verify, info, plugins, sweep, install.

Exit codes (documented in README):
  0 SAFE, 1 UNSAFE, 2 UNKNOWN,
  3 bad input (arguments, scenario file, grid file),
  4 a backend, strategy or encoding is unknown or not available here,
  5 an install failed,
  6 internal error (a bug: rerun with --debug for the traceback).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, NoReturn
from collections.abc import Sequence

EXIT_SAFE, EXIT_UNSAFE, EXIT_UNKNOWN = 0, 1, 2
EXIT_INPUT, EXIT_PLUGIN, EXIT_INSTALL, EXIT_INTERNAL = 3, 4, 5, 6


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # argparse would exit 2, which means UNKNOWN here
        self.print_usage(sys.stderr)
        print(f"voxcegar: error: {message}", file=sys.stderr)
        sys.exit(EXIT_INPUT)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="voxcegar", description="Prove a robot motion collision-free against a voxel "
                "environment, or show the first collision, by model checking with selective refinement.")
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    p.add_argument("--version", action="version", version=f"voxcegar {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    v = sub.add_parser("verify", help="verify a scenario")
    v.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                   help="scenario files (TOML) or glob patterns; several: the exit code is the worst (the largest)")
    v.add_argument("--backend", help="model checker (see `voxcegar plugins`; default explicit)")
    v.add_argument("--base", type=int, help="Base-resolution to start from (power of two; default 4)")
    v.add_argument("--max", type=int, dest="max", help="Max-resolution (power of two; default: the grid's)")
    v.add_argument("--refine", help="refinement strategy (default single)")
    v.add_argument("--encoding", help="environment encoding (default: the backend's preferred one)")
    v.add_argument("--timeout", type=float, help="global time limit in seconds (UNKNOWN when reached)")
    v.add_argument("--json", metavar="PATH", help="write the machine-readable report here")
    v.add_argument("--paper-mode", action="store_true",
                   help="no Max-res check of counterexamples: refine until the hit voxel is at Max (as the paper)")
    v.add_argument("--option", "-o", action="append", default=[], metavar="KEY=VALUE",
                   help="backend option, repeatable (e.g. -o state_limit=100000)")
    v.add_argument("--solver", help="bmc backend: pySMT solver name (default z3)")
    v.add_argument("--engine", help="nuxmv backend: bdd, ic3 or bmc")
    v.add_argument("--keep-files", action="store_true", help="SMV backends: keep the model and trace files")
    v.add_argument("--figure", metavar="PATH.png", help="draw the evolution of the abstract grid")
    v.add_argument("--report", metavar="PATH.html",
                   help="write a self-contained interactive 3D HTML report (plotly.js is vendored: nothing extra)")
    v.add_argument("--quiet", "-q", action="store_true", help="no progress and no table, only the verdict line")
    v.add_argument("--junit", metavar="PATH.xml",
                   help="write JUnit XML: one test case per scenario, UNSAFE a failure, UNKNOWN or bad input an error")
    v.add_argument("--format", choices=["text", "json"], default="text",
                   help="json: the JSON report on stdout (a list for several scenarios), the rest on stderr")
    v.add_argument("--strict", action="store_true",
                   help="treat warnings (motion outside the grid, unfilled mesh, unreachable segment) as errors")

    i = sub.add_parser("info", help="describe an environment file (any source: binvox, npy, mesh, point cloud, OctoMap)")
    i.add_argument("grid", help="environment file")
    i.add_argument("--json", metavar="PATH", help="write the facts as JSON")

    sub.add_parser("plugins", help="list registered backends, strategies and encodings")

    sw = sub.add_parser("sweep", help="run every Base <= Max pair (tables like the paper's III-V), CSV + heatmap")
    sw.add_argument("scenario", help="scenario file (TOML)")
    sw.add_argument("--base", metavar="N,N,...", help="Base-resolutions (default 2, 4, ... below the largest Max)")
    sw.add_argument("--max", dest="max", metavar="N,N,...",
                    help="Max-resolutions (default 2, 4, ... up to the scenario's verify.max, else the grid's)")
    sw.add_argument("--backend", metavar="NAME,...", help="backends (default: the scenario's, else explicit)")
    sw.add_argument("--refine", metavar="NAME,...", help="refinement strategies (default: the scenario's, else single)")
    sw.add_argument("--encoding", help="environment encoding (default: each backend's preferred one)")
    sw.add_argument("--timeout-per-run", type=float, default=600.0, metavar="S",
                    help="time limit of one cell's loop, seconds (default 600); over it the cell shows 'timeout'")
    sw.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N",
                    help="cells at a time on the local process pool (default: the number of cores)")
    sw.add_argument("--output", required=True, metavar="DIR", help="folder for sweep_<scenario>.csv and .png")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="run the cells on this Dask scheduler (the dask extra)")
    sw.add_argument("--paper-mode", action="store_true", help="as verify --paper-mode, in every cell")
    sw.add_argument("--quiet", "-q", action="store_true", help="no line per finished cell")

    # commands that plugins add (the SMV plugin adds `install`): core imports no backend
    from . import plugins
    for name, cmd in sorted(plugins.commands().items()):
        c = sub.add_parser(name, help=cmd.help)
        cmd.add_arguments(c)
        c.set_defaults(_run=cmd.run)
    return p


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("voxcegar")
    except PackageNotFoundError:  # running from a checkout that is not installed
        return "unknown (not installed)"


def default_encoding(scenario: Any, backend_cls: Any) -> str:
    """The encoding when none is chosen: ``touched`` for an arm (its many large spheres would make the probe
    models grow with (2R+1)^3), else the backend's preference."""
    arm = getattr(scenario, "arm", None) is not None or getattr(getattr(scenario, "body", None), "part_kind", "") == "link"
    return "touched" if arm else backend_cls.preferred_encoding


def main(argv: Sequence[str] | None = None) -> int:
    keep_freed_memory()  # large numpy temporaries reuse the heap's pages (core/heap.py): speed only
    try:
        parser = _parser()
    except Exception as exc:  # a broken plugin must not give a traceback either
        code, msg = _classify(exc)
        print(f"voxcegar: {msg}", file=sys.stderr)
        return code
    args = parser.parse_args(argv)
    try:
        builtin = {"verify": _verify_all, "info": _info, "plugins": _plugins, "sweep": _sweep}
        return builtin[args.command](args) if args.command in builtin else args._run(args)
    except KeyboardInterrupt:
        print("voxcegar: interrupted", file=sys.stderr)
        return EXIT_UNKNOWN
    except Exception as exc:  # one line, never a traceback, unless asked
        code, msg = _classify(exc)
        if args.debug:
            raise
        print(f"voxcegar: {msg}", file=sys.stderr)
        return code


def _classify(exc: Exception) -> tuple[int, str]:
    """Exit code and one line, by the error's class (core/errors.py); anything else is a bug."""
    from .errors import EXIT_CODES
    for cls, code in EXIT_CODES:
        if isinstance(exc, cls):
            return code, str(exc)
    return EXIT_INTERNAL, f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)"


from .errors import InputError as _InputError  # noqa: E402  (bad arguments: exit 3)
from .heap import keep_freed_memory  # noqa: E402


def _console(quiet: bool, stderr: bool = False) -> Any:
    from rich.console import Console
    # a pipe or a file gets a table wide enough not to wrap; a terminal keeps its own width
    return Console(stderr=stderr, quiet=quiet, highlight=False, emoji=False, width=None if sys.stdout.isatty() else 120)


def _verify(args: argparse.Namespace) -> int:
    from .loop import run
    from .report import build_report, render
    from .scenario import load_scenario, resolve_verify

    t0 = time.perf_counter()
    scenario = load_scenario(args.scenario)
    cfg = resolve_verify(scenario, {"base": args.base, "max": args.max, "backend": args.backend,
                                    "refine": args.refine, "encoding": args.encoding, "timeout": args.timeout})
    backend, backend_detail, refiner, encoding = _select(args, scenario, cfg)
    for flag, path in (("--json", args.json), ("--figure", args.figure), ("--report", args.report)):
        _check_writable(flag, path)
    if args.figure:
        _need("matplotlib", "--figure", "figures")
    if args.report:
        from .html import PLOTLY_JS
        if not PLOTLY_JS.is_file():  # the vendored plotly.js is package data; without it, the plotly package's
            _need("plotly", "--report", "report")

    from .loop import PrepareTimeout, problem_from
    base = cfg["base"]
    deadline = None if cfg["timeout"] is None else t0 + cfg["timeout"]
    try:
        problem = problem_from(scenario, cfg["max"], source=str(args.scenario),
                               max_source="command line" if args.max is not None else None, base=base,
                               base_source="command line" if args.base is not None else None, deadline=deadline,
                               envelope=getattr(encoding, "layout", "probe") != "rows")
    except PrepareTimeout as exc:  # no verdict without a check: UNKNOWN, with the limit the user gave
        from .report import unknown_report
        report = unknown_report(name=scenario.name, scenario=str(args.scenario),
                                reason=f"timeout after {cfg['timeout']:g} s (the limit you gave), while {exc}",
                                backend=backend.name, backend_detail=backend_detail, base=base,
                                max_res=exc.max_res, refine=refiner.name, encoding=encoding.name,
                                paper_mode=args.paper_mode, clearance=scenario.clearance,
                                notes=exc.notes, warnings=list(scenario.warnings))
        return _early_unknown(args, report, t0)
    for w in problem.warnings:
        print(f"voxcegar: warning: {w}", file=sys.stderr)
    if args.strict and problem.warnings:
        raise _InputError(f"{args.scenario}: --strict: {len(problem.warnings)} warning(s), the first: "
                          f"{problem.warnings[0]}")

    console = _console(args.quiet, stderr=args.format == "json")
    tty = _human(args).isatty() and not args.quiet
    progress, stop = _progress(tty, console)
    try:
        # the time limit counts from the start of the command, loading and preparation included
        outcome = run(problem, backend, refiner, encoding, base, paper_mode=args.paper_mode,
                      timeout=cfg["timeout"], started=t0, progress=progress,
                      snapshots=bool(args.figure or args.report))
    finally:
        stop()
    report = build_report(problem, outcome, scenario=str(args.scenario), backend=backend.name,
                          backend_detail=backend_detail, base=base, max_res=problem.grid.resolution,
                          refine=refiner.name, encoding=encoding.name, paper_mode=args.paper_mode)
    report["seconds_total"] = round(time.perf_counter() - t0, 4)
    _name_contact(report, problem, outcome, scenario)
    args.last_report = report
    code = {"safe": EXIT_SAFE, "unsafe": EXIT_UNSAFE}.get(report["verdict"], EXIT_UNKNOWN)
    # the verdict first: an output step that fails afterwards must not hide it
    if args.quiet:
        print(_verdict_line(report), flush=True, file=_human(args))
    else:
        render(report, console)
    failed = _write_outputs(args, report, problem, outcome, scenario)
    kept = [it.stats["files"] for it in outcome.iterations if "files" in it.stats]
    if kept:
        print(f"voxcegar: kept the checker's files of {len(kept)} check(s): {kept[0]}"
              + (f" .. {kept[-1]}" if len(kept) > 1 else ""), file=sys.stderr)
    for f in failed:
        print(f"voxcegar: error: could not write {f}", file=sys.stderr)
    return code  # the verdict's code even when an output failed (said on stderr above)


def _select(args: argparse.Namespace, scenario: Any, cfg: dict[str, Any]) -> tuple[Any, str, Any, Any]:
    """The backend (with its options), its detail line, the strategy and the encoding; fails at selection."""
    from . import plugins
    from .backend import LOOP_NEEDS, PROOF, missing_capabilities
    given = {"backend": args.backend, "refine": args.refine, "encoding": args.encoding}
    backend_cls = _named(scenario, given, "backend", cfg["backend"],
                         lambda n: plugins.get_backend(n, requires=LOOP_NEEDS))
    refiner = _named(scenario, given, "refine", cfg["refine"], plugins.get_refiner)()
    encoding_name = cfg["encoding"] or default_encoding(scenario, backend_cls)
    encoding = _named(scenario, given, "encoding", encoding_name, plugins.get_encoding)()
    try:
        backend = backend_cls(**_backend_options(args))
    except ValueError as exc:
        raise plugins.PluginError(str(exc)) from None
    _, backend_detail = backend_cls.availability()
    if missing_capabilities(backend, {PROOF}):
        print(f"voxcegar: warning: backend {backend.name} with these options never proves SAFE: a run without a "
              f"collision ends UNKNOWN", file=sys.stderr)
    return backend, backend_detail, refiner, encoding


def _early_unknown(args: argparse.Namespace, report: dict[str, Any], t0: float) -> int:
    """Say and write the report of a run that ended before its first check."""
    from .report import what_next, write_json
    report["seconds_total"] = round(time.perf_counter() - t0, 4)
    args.last_report = report
    print(_verdict_line(report), flush=True, file=_human(args))
    if not args.quiet:
        print(what_next(report), flush=True, file=_human(args))
    if args.json:
        write_json(report, args.json)
        if not args.quiet:
            print(f"wrote {args.json}", file=sys.stderr)
    return EXIT_UNKNOWN


def _write_outputs(args: argparse.Namespace, report: dict[str, Any], problem: Any, outcome: Any,
                   scenario: Any) -> list[str]:
    """--json, --figure, --report, each after the verdict is out; what failed (said, not raised)."""
    from .report import write_json
    failed = []
    for what, write in (("--json", lambda: write_json(report, args.json) if args.json else None),
                        ("--figure", lambda: _figure(problem, outcome, args.figure) if args.figure else None),
                        ("--report", lambda: _html(report, problem, outcome, scenario, args.report)
                         if args.report else None)):
        try:
            write()
        except Exception as exc:  # report it, keep the verdict's exit code
            if args.debug:
                raise
            failed.append(f"{what}: {type(exc).__name__}: {exc}")
            continue
        path = {"--json": args.json, "--figure": args.figure, "--report": args.report}[what]
        if path and not args.quiet:
            print(f"wrote {path}", file=sys.stderr)
    return failed


def _human(args: argparse.Namespace) -> Any:
    """Where the words for a person go: stdout, or stderr when stdout carries the JSON (--format json)."""
    return sys.stderr if getattr(args, "format", "text") == "json" else sys.stdout


#: the order of "worst" for several scenarios: the largest code wins (see _verify_all)
def _scenario_files(patterns: Sequence[str]) -> list[str]:
    """Scenario arguments -> files: a pattern with *, ? or [ is a glob (sorted; matching nothing is bad input)."""
    import glob
    out: list[str] = []
    for pat in patterns:
        if any(ch in pat for ch in "*?[") and not Path(pat).exists():
            found = sorted(glob.glob(pat, recursive=True))
            if not found:
                raise _InputError(f"command line: {pat}: no scenario file matches")
            out += found
        else:
            out.append(pat)
    return list(dict.fromkeys(out))


def _verify_all(args: argparse.Namespace) -> int:
    """verify one or several scenarios. Exit code: the worst, i.e. the largest code of any scenario: an error
    that kept a scenario from being judged (3 bad input, 4 plugin, 6 internal) over UNKNOWN (2: no answer, it may
    hide a collision) over UNSAFE (1: a confirmed collision) over SAFE (0). Any code but 0 fails a CI gate."""
    from .junit import CaseResult, write_junit
    files = _scenario_files(args.scenarios)
    many = len(files) > 1
    outputs = {"--json": args.json, "--figure": args.figure, "--report": args.report}
    for flag, path in outputs.items():
        if path and many and "{stem}" not in path:
            raise _InputError(f"command line: {flag} {path}: with several scenarios the path needs {{stem}} "
                              f"(the scenario file's name without .toml), e.g. out/{{stem}}.json")
    _check_writable("--junit", args.junit)
    per_file = {f: {flag: (path.replace("{stem}", Path(f).stem) if path else None)
                    for flag, path in outputs.items()} for f in files}
    stems = [Path(f).stem for f in files]
    if many and len(set(stems)) < len(stems) and any(outputs.values()):
        dup = next(s for s in stems if stems.count(s) > 1)
        raise _InputError(f"command line: two scenarios named {dup!r}: {{stem}} would give both the same output")
    for f in files:  # every output path before any work
        for flag, path in per_file[f].items():
            _check_writable(flag, path)
    results, reports = [], []
    for f in files:
        args.scenario, args.last_report = f, None
        args.json, args.figure, args.report = (per_file[f][k] for k in ("--json", "--figure", "--report"))
        t = time.perf_counter()
        try:
            code, err = _verify(args), None
        except KeyboardInterrupt:
            raise
        except Exception as exc:
            if args.debug:
                raise
            code, err = _classify(exc)
            print(f"voxcegar: {err}", file=sys.stderr)
        results.append(CaseResult(f, code, args.last_report, err, time.perf_counter() - t))
        reports.append(args.last_report if args.last_report is not None else
                       {"scenario": f, "verdict": None, "error": err, "exit_code": code})
    if args.format == "json":
        from .report import _jsonable
        print(json.dumps(reports[0] if not many else reports, indent=2, default=_jsonable)
              if (many or results[0].report is not None) else "", end="\n" if (many or results[0].report) else "")
    if args.junit:
        try:
            write_junit(results, args.junit)
            print(f"wrote {args.junit}", file=sys.stderr)
        except OSError as exc:
            print(f"voxcegar: error: could not write --junit: {exc}", file=sys.stderr)
    if many:
        worst = max(r.code for r in results)
        print(f"{len(files)} scenarios: " + ", ".join(
            f"{sum(1 for r in results if (r.report or {}).get('verdict') == v)} {v.upper()}"
            for v in ("safe", "unsafe", "unknown")) + f", {sum(1 for r in results if r.report is None)} not run; "
              f"exit {worst}", file=_human(args))
        return worst
    return results[0].code


def _name_contact(report: dict[str, Any], problem: Any, outcome: Any, scenario: Any) -> None:
    """Add to the contact where it is along its segment (metres, the segment's own pose numbers) and, for a
    boxes environment, the name of the box the contacted voxel meets."""
    from .report import locate_on_segment
    c = report.get("counterexample")
    k = c.get("contact") if c else None
    if not c or not k:
        return
    k.update(locate_on_segment(problem.graph, outcome.graph, k))
    env = scenario.environment
    box = c["voxel"]["box"]
    if env.kind == "boxes" and box is not None:
        names = [n for (lo, hi), n in zip(env.boxes, env.box_names or [None] * len(env.boxes), strict=True)
                 if n and all(lo[i] <= box[1][i] and box[0][i] <= hi[i] for i in range(3))]
        if names:
            k["obstacle"] = names[0]


def _html(report: dict[str, Any], problem: Any, outcome: Any, scenario: Any, path: str) -> None:
    from .html import write_html
    try:
        text = Path(scenario.path).read_text(encoding="utf-8", errors="replace")
    except OSError:
        text = None
    write_html(report, problem, outcome, path, scenario_text=text)


def _figure(problem: Any, outcome: Any, path: str) -> None:
    from .figure import draw_evolution
    draw_evolution(problem, outcome, path)


def _named(scenario: Any, given: dict[str, Any], key: str, name: str, pick: Any) -> Any:
    """A plugin by name; when the name came from the scenario file, the error names file and key."""
    from .plugins import PluginError
    try:
        return pick(name)
    except PluginError as exc:
        if given.get(key) is None and key in scenario.verify:
            raise PluginError(f"{scenario.path}: verify.{key} = {name!r}: {exc}") from None
        raise


def _check_writable(flag: str, path: str | None) -> None:
    """Refuse an output path whose folder is missing or not writable before any work is done."""
    import os
    if path is None:
        return
    folder = Path(path).resolve().parent
    if not folder.is_dir():
        raise _InputError(f"command line: {flag} {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or Path(path).is_dir():
        raise _InputError(f"command line: {flag} {path}: cannot write there")


def _need(module: str, feature: str, extra: str) -> None:
    import importlib.util
    from .plugins import PluginError
    if importlib.util.find_spec(module) is None:
        raise PluginError(f"{feature} needs {module}: pip install 'voxcegar[{extra}]'")


def _verdict_line(report: dict[str, Any]) -> str:
    from .report import verdict_text
    return verdict_text(report)


def _backend_options(args: argparse.Namespace) -> dict[str, Any]:
    opts: dict[str, Any] = {}
    for item in args.option:
        if "=" not in item:
            raise _InputError(f"command line: --option {item!r}: expected KEY=VALUE")
        k, v = item.split("=", 1)
        opts[k.strip()] = _parse_value(v.strip())
    if args.solver:
        opts["solver"] = args.solver
    if args.engine:
        opts["engine"] = args.engine
    if args.keep_files:
        opts["keep_files"] = "true"
    return opts  # raw strings: the backend converts them by its declared types (Backend.parse_options)


def _parse_value(v: str) -> Any:
    """The text as given: only the backend knows an option's type (Backend.parse_options)."""
    return v


def _progress(tty: bool, console: Any) -> tuple[Any, Any]:
    """A rich status line while checking (only on a terminal)."""
    if not tty:
        return None, lambda: None
    status = console.status("starting")
    status.start()
    state: dict[str, Any] = {}

    def update(_kind: str, info: dict[str, Any]) -> None:  # the loop's say(kind, info); every kind updates the line
        state.update(info)
        msg = f"check {state.get('iteration', '?')}: {state.get('leaves', '?')} leaves"
        if "states" in state:
            msg += f", {state['states']} states"
        if "depth" in state:
            msg += f", depth {state['depth']}"
        status.update(msg)

    return update, status.stop


def _info(args: argparse.Namespace) -> int:
    from .grid import GridError
    from .sources import sniff

    path = Path(args.grid)
    _check_writable("--json", args.json)
    if not path.is_file():
        raise GridError(f"{path}: no such file")
    cls = sniff(path)
    if cls is None:
        raise GridError(f"{path}: no environment source recognises this file (voxcegar plugins lists them)")
    facts = {"file": str(path), "source": cls.name, **cls.info(path)}
    for k, v in facts.items():
        print(f"{k:12s} {v}")
    if args.json:
        Path(args.json).write_text(json.dumps(facts, indent=2) + "\n")
    return 0


def _plugins(args: argparse.Namespace) -> int:  # noqa: ARG001  (every subcommand handler takes the parsed args)
    from . import plugins
    from rich.table import Table

    console = _console(False)
    t = Table(title="backends")
    for c in ("name", "available", "detail", "capabilities", "options"):
        t.add_column(c)
    for name, cls in sorted(plugins.backends().items()):
        ok, detail = cls.availability()
        t.add_row(name, "yes" if ok else "no", detail, ", ".join(sorted(cls.capabilities)),
                  ", ".join(sorted(cls.options)))
    console.print(t)
    for title, table in (("refinement strategies", plugins.refiners()), ("encodings", plugins.encodings())):
        t = Table(title=title)
        t.add_column("name")
        t.add_column("description")
        for name, cls in sorted(table.items()):
            t.add_row(name, cls.description)
        console.print(t)
    dist = [p for p in plugins.pm.list_name_plugin() if not p[0].startswith("voxcegar.")]
    if dist:
        console.print("third-party plugins: " + ", ".join(str(n) for n, _ in dist))
    return 0


def _int_list(text: str, flag: str) -> list[int]:
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise _InputError(f"command line: {flag} = {text!r}: expected comma-separated integers") from None
    from .grid import is_pow2
    bad = [v for v in vals if not is_pow2(v)]
    if not vals or bad:
        raise _InputError(f"command line: {flag} = {text!r}: "
                          f"{'no value' if not vals else f'{bad[0]} is not a power of two'}")
    return vals


def _name_list(text: str, flag: str) -> list[str]:
    names = list(dict.fromkeys(v.strip() for v in text.split(",") if v.strip()))
    if not names:
        raise _InputError(f"command line: {flag} = {text!r}: no name")
    return names


def _sweep(args: argparse.Namespace) -> int:
    import importlib.util
    from rich.console import Console

    from . import plugins, sweep
    from .environment import load_grid, max_grid
    from .scenario import load_scenario, resolve_verify

    stem = f"sweep_{Path(args.scenario).stem}"
    try:  # output folder first, before any work (as verify does with --json / --figure)
        out = sweep.check_output(args.output, [f"{stem}.csv", f"{stem}.png"])
    except sweep.SweepError as exc:
        raise _InputError(str(exc)) from None
    scenario = load_scenario(args.scenario)
    cfg = resolve_verify(scenario, {})
    if not args.timeout_per_run > 0 or args.timeout_per_run != args.timeout_per_run:
        raise _InputError(f"command line: --timeout-per-run = {args.timeout_per_run}: must be positive")
    if args.jobs < 1:
        raise _InputError(f"command line: --jobs = {args.jobs}: must be at least 1")
    grid, _ = load_grid(scenario.environment, source=str(args.scenario))
    res = cfg["max"] or grid.resolution  # default top: the scenario's verify.max, else the grid's resolution
    maxes = _int_list(args.max, "--max") if args.max else [1 << i for i in range(1, res.bit_length()) if 1 << i <= res]
    # default bases: every power of two from 2 up to the largest Max (only pairs with base <= max run)
    bases = _int_list(args.base, "--base") if args.base else [1 << i for i in range(1, max(maxes).bit_length())]
    bases = bases or [1]  # --max 1
    for m in maxes:
        max_grid(grid, m, "command line")  # GridError (exit 3) for a Max above the grid's resolution
    backends = _name_list(args.backend, "--backend") if args.backend else [cfg["backend"]]
    refines = _name_list(args.refine, "--refine") if args.refine else [cfg["refine"]]
    for b in backends:
        plugins.get_backend(b)
    for r in refines:
        plugins.get_refiner(r)
    if args.encoding:
        plugins.get_encoding(args.encoding)
    if importlib.util.find_spec("matplotlib") is None:
        raise plugins.PluginError("the sweep heatmap needs matplotlib: pip install 'voxcegar[figures]'")
    cells = sweep.cells_for(args.scenario, bases, maxes, backends, refines, args.timeout_per_run, args.encoding,
                            args.paper_mode)
    if not cells:
        raise _InputError(f"command line: --base {args.base} --max {args.max}: no pair with base <= max")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _InputError(f"command line: --output {args.output}: cannot create the folder: {exc}") from None

    def progress(done: int, total: int, row: dict) -> None:
        if not args.quiet:
            print(f"[{done}/{total}] {row['backend']} {row['refine']} base {row['base']} max {row['max']}: "
                  f"{row['status']} {sweep.cell_text(row)}", file=sys.stderr, flush=True)

    try:
        rows = sweep.run_sweep(cells, jobs=args.jobs, scheduler=args.scheduler, progress=progress)
    except sweep.SweepError as exc:
        if exc.kind == "plugin":
            raise plugins.PluginError(str(exc)) from None
        raise _InputError(str(exc)) from None
    csv_path = sweep.write_csv(rows, out / f"{stem}.csv")  # the results first: nothing that renders can lose them
    # names are data: no markup, no emoji codes, no highlighting
    console = Console(highlight=False, markup=False, emoji=False, width=None if sys.stdout.isatty() else 160)
    for t in sweep.tables(rows, scenario.name):
        console.print(t)
    console.print(f"wrote {csv_path}")
    png_path = sweep.write_heatmap(rows, out / f"{stem}.png", f"{scenario.name} ({Path(args.scenario).name})")
    console.print(f"wrote {png_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
