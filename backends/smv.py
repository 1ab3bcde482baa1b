"""The SMV backends: ``nusmv`` (NuSMV 2.5.4, BDD) and ``nuxmv`` (nuXmv, IC3 by default).

Both translate the model with :mod:`.smv_emit`, run the checker with
:mod:`.smv_run` and read its answer with :mod:`.smv_trace`. Every counterexample
is replayed on the model (:func:`voxcegar.core.result.replay`) before it is
returned; one that does not replay is a BackendError.

Binary discovery: ``nusmv`` looks at ``$VOXCEGAR_NUSMV``, then ``NuSMV`` on PATH,
then the install location ``$VOXCEGAR_HOME/bin/NuSMV`` (default
``~/.cache/voxcegar/bin/NuSMV``, see :mod:`.nusmv_install`). ``nuxmv`` looks at
``$VOXCEGAR_NUXMV``, then ``nuXmv`` and ``nuxmv`` on PATH.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
from functools import lru_cache
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from voxcegar.core.errors import ModelError
from voxcegar.core.backend import Backend
from voxcegar.core.hookspecs import hookimpl
from voxcegar.core.model import Model, evaluate
from voxcegar.core.result import (BackendError, CheckResult, ProgressFn, Proof, TraceError, Verdict,
                                  replay)

from . import nusmv_install
from .smv_emit import WORD_MIN, Emitted, emit
from .smv_run import RunOutput, run_checker
from .smv_trace import TraceParseError, parse_output, to_trace

VERSION_RE = re.compile(r"This is (NuSMV|nuXmv) ([0-9][\w.\-]*)")


@lru_cache(maxsize=32)
def _version(path: str, mtime: float) -> tuple[bool, str]:  # noqa: ARG001  (mtime: in the cache key, so a rebuilt binary is probed again)
    try:
        proc = subprocess.run([path, "-h"], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, timeout=20, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return False, f"{path} does not run: {exc}"
    m = VERSION_RE.search(proc.stdout.decode("utf-8", "replace"))
    if not m:
        return False, f"{path} does not print a NuSMV/nuXmv banner"
    return True, f"{m.group(1)} {m.group(2)}"


def binary_version(path: str) -> tuple[bool, str]:
    """(runs, "NuSMV 2.5.4"-style product and version, or why it does not run)."""
    try:
        mtime = os.stat(path).st_mtime
    except OSError as exc:
        return False, f"{path}: {exc.strerror}"
    return _version(path, mtime)


class _SmvBackend(Backend):
    """Shared machinery; subclasses give the discovery and the command scripts."""

    env_var: ClassVar[str]
    path_names: ClassVar[tuple[str, ...]]
    product: ClassVar[str]
    capabilities = frozenset({"proof", "inputs", "choice"})
    preferred_encoding = "touched"

    # ---------------------------------------------------------- discovery

    @classmethod
    def install_location(cls) -> Path | None:
        return None

    @classmethod
    def find_binary(cls) -> tuple[str | None, str]:
        """(path, how it was found) or (None, why not)."""
        env = os.environ.get(cls.env_var)
        if env:
            p = Path(env)
            if p.is_file() and os.access(p, os.X_OK):
                return str(p), f"${cls.env_var}"
            return None, f"${cls.env_var}={env} is not an executable file"
        for n in cls.path_names:
            w = shutil.which(n)
            if w:
                return w, "PATH"
        loc = cls.install_location()
        if loc is not None and loc.is_file() and os.access(loc, os.X_OK):
            return str(loc), "install location"
        return None, cls.missing_hint()

    @classmethod
    def missing_hint(cls) -> str:
        return f"no {cls.product} binary (set ${cls.env_var} or put {' / '.join(cls.path_names)} on PATH)"

    @classmethod
    def availability(cls) -> tuple[bool, str]:
        path, how = cls.find_binary()
        if path is None:
            return False, how
        ok, ver = binary_version(path)
        if not ok:
            return False, ver
        if not ver.startswith(cls.product):
            return False, f"{path} is {ver}, not {cls.product}"
        return True, f"{path} ({ver}, via {how})"

    # ---------------------------------------------------------- checking

    def commands(self, prop: str) -> list[str]:
        raise NotImplementedError

    def proof_kind(self) -> Proof | None:
        """The proof a ``true`` answer gives, or None when it gives none (bounded engines)."""
        raise NotImplementedError

    def check(self, model: Model, *, timeout: float | None = None,
              progress: ProgressFn | None = None) -> CheckResult:
        t0 = time.perf_counter()
        path, how = self.find_binary()
        if path is None:
            raise BackendError(f"backend {self.name} is not available: {how}")
        em = emit(model, int(self.opts.get("word_min", WORD_MIN)))
        t_emit = time.perf_counter() - t0
        stats: dict[str, Any] = {"model_bytes": len(em.text.encode("ascii")), "emit_seconds": t_emit,
                                 "helpers": em.helpers, "binary": path}
        if progress is not None:
            progress({"phase": "emitted", "model_bytes": stats["model_bytes"]})
        remaining = None if timeout is None else max(0.1, timeout - t_emit)
        run = run_checker(path, em.text, ["set traces_show_defines 0", *self.commands(em.property)],
                          timeout=remaining, keep_files=bool(self.opts.get("keep_files")),
                          memory_mb=int(self.opts.get("memory_mb", 0)))
        stats.update(checker_seconds=run.seconds, peak_memory_mb=round(run.peak_kb / 1024, 1))
        if run.workdir is not None:
            stats["files"] = str(run.workdir)
        if run.timed_out:
            return self._unknown(f"timeout: {self.product} did not finish in the {timeout:.3g} s left of the time limit", t0, stats)
        if run.out_of_memory:
            return self._unknown(f"out of memory: {self.product} hit the {self.opts['memory_mb']} MB limit",
                                 t0, stats)
        return self._interpret(model, em, run, t0, stats)

    def _unknown(self, reason: str, t0: float, stats: dict[str, Any]) -> CheckResult:
        return CheckResult(Verdict.UNKNOWN, self.name, reason=reason, seconds=time.perf_counter() - t0,
                           stats=stats)

    def _interpret(self, model: Model, em: Emitted, run: RunOutput, t0: float,
                   stats: dict[str, Any]) -> CheckResult:
        try:
            results, _ = parse_output(run.stdout)
        except TraceParseError as exc:
            raise BackendError(f"{self.product}: unparsable output ({exc})\n{run.tail()}") from None
        if len(results) != 1:
            raise BackendError(f"{self.product}: expected one result for {em.property}, found "
                               f"{len(results)}\n{run.tail()}")
        res = results[0]
        if res.status == "true":
            proof = self.proof_kind()
            if proof is None:
                return self._unknown(f"{self.product} engine {self.opts.get('engine')} found no counterexample"
                                     f"{'' if res.bound is None else f' up to bound {res.bound}'}; "
                                     "a bounded engine gives no proof", t0, stats)
            return CheckResult(Verdict.SAFE, self.name, proof=proof, seconds=time.perf_counter() - t0,
                               stats=stats)
        if res.status == "unknown":
            bound = "" if res.bound is None else f" up to bound {res.bound}"
            return self._unknown(f"{self.product} found no proof or counterexample{bound}", t0, stats)
        if res.trace is None:
            raise BackendError(f"{self.product}: a false result without a trace\n{run.tail()}")
        try:
            raw = to_trace(res.trace, em.model or model, em.state, em.inputs, next(iter(model.invariants)))
        except TraceParseError as exc:
            raise BackendError(f"{self.product}: unreadable trace ({exc})\n{run.tail()}") from None
        for step in raw.steps:  # shifted variables (smv_fit): back to the IR's values
            for n, off in em.offsets.items():
                step[n] += off
        last = {k: v for k, v in raw.steps[-1].items()}
        env = {k: np.int64(v) for k, v in last.items()}
        violated = [n for n, e in model.invariants.items() if not bool(evaluate(e, env, model))]
        if not violated:
            bad = self._range_violation(model, em, raw.steps[-1])
            if bad:
                raise ModelError(f"model {model.name}: {bad}")  # the same error every backend raises
            raise BackendError(f"{self.product} trace ends in a state where every invariant holds")
        raw.invariant = violated[0]
        try:
            cut = replay(model, raw)
        except TraceError as exc:
            raise BackendError(f"{self.product} counterexample does not replay: {exc}") from None
        stats["trace_length"] = cut.length
        return CheckResult(Verdict.UNSAFE, self.name, trace=cut, seconds=time.perf_counter() - t0, stats=stats)

    @staticmethod
    def _range_violation(model: Model, em: Emitted, step: dict[str, int]) -> str | None:
        env = {k: np.int64(v) for k, v in step.items()}
        for _, (v, k) in em.range_checks.items():
            val = int(evaluate(model.next[v][k], env, model))
            lo, hi = model.state[v].span()
            if not lo <= val <= hi:
                return f"next value of {v} (option {k}) is {val}, outside {lo}..{hi}, in a reachable state"
        return None


class NuSMVBackend(_SmvBackend):
    name = "nusmv"
    description = "NuSMV 2.5.4: BDD reachability (check_invar), complete, shortest counterexamples"
    capabilities = frozenset({"proof", "shortest", "inputs", "choice"})
    env_var = "VOXCEGAR_NUSMV"
    path_names = ("NuSMV",)
    product = "NuSMV"
    options = {
        "keep_files": (bool, False, "keep the temp dir with model.smv, the script and the output"),
        "memory_mb": (int, 0, "address-space limit for the checker in MB (0 = none); hitting it gives UNKNOWN"),
        "word_min": (int, WORD_MIN, "write a state variable with at least this many values as a bit-vector word"),
        "reorder": (bool, False, "enable dynamic BDD variable reordering"),
    }

    @classmethod
    def install_location(cls) -> Path | None:
        return nusmv_install.installed_binary()

    @classmethod
    def missing_hint(cls) -> str:
        return (f"no NuSMV binary (set $VOXCEGAR_NUSMV, put NuSMV on PATH, or run `voxcegar install nusmv`"
                f" to build it into {nusmv_install.installed_binary()})")

    def commands(self, prop: str) -> list[str]:
        pre = ["set dynamic_reorder 1"] if self.opts["reorder"] else []
        return [*pre, "go", f"check_invar -P {prop}"]

    def proof_kind(self) -> Proof | None:
        return Proof.BDD_FIXPOINT


class NuXmvBackend(_SmvBackend):
    name = "nuxmv"
    description = "nuXmv (user-installed): IC3 by default, or BDD, or BMC (bounded: never SAFE)"
    env_var = "VOXCEGAR_NUXMV"
    path_names = ("nuXmv", "nuxmv")
    product = "nuXmv"
    options = {
        "engine": (("ic3", "bdd", "bmc"), "ic3", "ic3 (complete), bdd (complete, shortest traces) or bmc (bounded: never SAFE)"),
        "bmc_length": (int, 30, "bound for engine=bmc"),
        "keep_files": (bool, False, "keep the temp dir with model.smv, the script and the output"),
        "memory_mb": (int, 0, "address-space limit for the checker in MB (0 = none); hitting it gives UNKNOWN"),
        "word_min": (int, WORD_MIN, "write a state variable with at least this many values as a bit-vector word"),
    }

    def __init__(self, **opts: Any) -> None:
        super().__init__(**opts)
        if self.opts["engine"] == "bdd":
            self.capabilities = frozenset({"proof", "shortest", "inputs", "choice"})  # type: ignore[misc]
        elif self.opts["engine"] == "bmc":
            self.capabilities = frozenset({"inputs", "choice"})  # type: ignore[misc]

    def commands(self, prop: str) -> list[str]:
        engine = self.opts["engine"]
        if engine == "ic3":
            return ["go", "build_boolean_model", f"check_invar_ic3 -P {prop}"]
        if engine == "bdd":
            return ["go", f"check_invar -P {prop}"]
        return ["go_bmc", f"check_invar_bmc -a een-sorensson -k {int(self.opts['bmc_length'])} -P {prop}"]

    def proof_kind(self) -> Proof | None:
        return {"ic3": Proof.IC3, "bdd": Proof.BDD_FIXPOINT}.get(self.opts["engine"])


@hookimpl
def register_backends(register):
    register(NuSMVBackend)
    register(NuXmvBackend)
