"""Run NuSMV / nuXmv on a model text with a command script, in a temp dir.

No shell, stdin at /dev/null, the script starts with ``set on_failure_script_quits 1``
(otherwise a failing command aborts the script and the process still exits 0).
A timeout kills the checker and is reported as such (the backend turns it into
UNKNOWN); a crash, a non-zero exit or a failed command is a
:class:`~voxcegar.core.result.BackendError` carrying the tail of the output. The
peak memory of the checker comes from ``wait4`` on its own pid, so other children
of this process do not distort it.
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

from voxcegar.core.result import BackendError

MODEL_FILE = "model.smv"
SCRIPT_FILE = "commands.cmd"
TAIL_LINES = 30


@dataclass
class RunOutput:
    stdout: str
    stderr: str
    returncode: Optional[int]      # None when killed by us (timeout)
    seconds: float
    peak_kb: int                   # peak resident set of the checker (ru_maxrss, KiB)
    timed_out: bool
    out_of_memory: bool
    workdir: Optional[Path]        # kept directory, or None when removed

    def tail(self, lines: int = TAIL_LINES) -> str:
        return tail(self.stdout, self.stderr, lines)


def tail(stdout: str, stderr: str, lines: int = TAIL_LINES) -> str:
    """The last lines of stdout and stderr, for error messages."""
    parts = []
    for label, text in (("stdout", stdout), ("stderr", stderr)):
        ls = [x for x in text.splitlines() if x.strip()]
        if ls:
            parts.append(f"--- {label} (last {min(lines, len(ls))} lines) ---\n" + "\n".join(ls[-lines:]))
    return "\n".join(parts) or "(no output)"


def script(commands: Sequence[str]) -> str:
    """The command script: ``set on_failure_script_quits 1``, the commands, ``quit``."""
    return "\n".join(["set on_failure_script_quits 1", *commands, "quit"]) + "\n"


#: stack for the checker: NuSMV flattens and type-checks recursively, and the default
#: 8 MB is small for models with deep (if balanced) define trees
STACK_BYTES = 1 << 30


def _limit(memory_mb: int):  # pragma: no cover - runs in the child
    def apply() -> None:
        soft, hard = resource.getrlimit(resource.RLIMIT_STACK)
        want = STACK_BYTES if hard == resource.RLIM_INFINITY else min(STACK_BYTES, hard)
        if soft != resource.RLIM_INFINITY and soft < want:
            resource.setrlimit(resource.RLIMIT_STACK, (want, hard))
        if memory_mb > 0:
            b = memory_mb * 1024 * 1024
            resource.setrlimit(resource.RLIMIT_AS, (b, b))
    return apply


def run_checker(binary: str, model_text: str, commands: Sequence[str], *,
                timeout: Optional[float] = None, keep_files: bool = False,
                memory_mb: int = 0) -> RunOutput:
    """Write the model and script into a temp dir, run the checker, collect its output.

    Raises BackendError when the checker cannot start, is killed by a signal or
    exits non-zero (unless that was our timeout or the memory limit).
    """
    work = Path(tempfile.mkdtemp(prefix="voxcegar-smv-"))
    try:
        (work / MODEL_FILE).write_text(model_text, encoding="ascii")
        (work / SCRIPT_FILE).write_text(script(commands), encoding="ascii")
        out_path, err_path = work / "stdout.txt", work / "stderr.txt"
        argv = [binary, "-int", "-source", SCRIPT_FILE, MODEL_FILE]
        t0 = time.perf_counter()
        with open(out_path, "wb") as out, open(err_path, "wb") as err:
            try:
                proc = subprocess.Popen(argv, cwd=work, stdin=subprocess.DEVNULL, stdout=out, stderr=err,
                                        start_new_session=True, preexec_fn=_limit(memory_mb))
            except OSError as exc:
                raise BackendError(f"cannot run {binary}: {exc}") from None
            timed_out = False
            status, usage = _wait(proc, timeout)
            if status is None:
                timed_out = True
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                _, status, usage = os.wait4(proc.pid, 0)
            proc.returncode = os.waitstatus_to_exitcode(status)
        seconds = time.perf_counter() - t0
        stdout = out_path.read_text(encoding="utf-8", errors="replace")
        stderr = err_path.read_text(encoding="utf-8", errors="replace")
        peak = int(usage.ru_maxrss)
        code = proc.returncode
        said = (stdout[-4000:] + stderr[-4000:]).lower()
        oom = bool(memory_mb) and not timed_out and code != 0 and (
            "out of memory" in said or "cannot allocate" in said or "memory exhausted" in said
            or peak * 1024 >= 0.8 * memory_mb * 1024 * 1024)
        res = RunOutput(stdout, stderr, None if timed_out else code, seconds, peak, timed_out, oom,
                        work if keep_files else None)
        if not timed_out and not oom and code != 0:
            how = f"was killed by signal {-code}" if code < 0 else f"exited with status {code}"
            where = f" (files kept in {work})" if keep_files else ""
            raise BackendError(f"{Path(binary).name} {how}{where}\n{res.tail()}")
        return res
    finally:
        if not keep_files:
            shutil.rmtree(work, ignore_errors=True)


def _wait(proc: subprocess.Popen, timeout: Optional[float]):
    """(wait status, rusage) of the child, or (None, None) on timeout."""
    deadline = None if timeout is None else time.monotonic() + timeout
    delay = 0.002
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid == proc.pid:
            return status, usage
        if deadline is not None and time.monotonic() >= deadline:
            return None, None
        time.sleep(delay)
        delay = min(delay * 2, 0.05)
