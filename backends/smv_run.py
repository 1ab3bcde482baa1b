"""Run NuSMV / nuXmv on a model text with a command script, in a temp dir.

No shell, stdin at /dev/null, the script starts with ``set on_failure_script_quits 1``
(otherwise a failing command aborts the script and the process still exits 0).
A timeout kills the checker and is reported as such (the backend turns it into
UNKNOWN); a crash, a non-zero exit or a failed command is a
:class:`~voxcegar.core.result.BackendError` carrying the tail of the output. The
peak memory of the checker is its VmHWM, sampled from /proc while it runs
(``ru_maxrss`` from ``wait4`` would also count the pre-exec copy of the Python
parent); runs too short to sample fall back to ``ru_maxrss``, an upper bound.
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
from collections.abc import Sequence

from voxcegar.core.result import BackendError

MODEL_FILE = "model.smv"
SCRIPT_FILE = "commands.cmd"
TAIL_LINES = 30


@dataclass
class RunOutput:
    stdout: str
    stderr: str
    returncode: int | None      # None when killed by us (timeout)
    seconds: float
    peak_kb: int                   # peak resident set of the checker (VmHWM, KiB)
    timed_out: bool
    out_of_memory: bool
    workdir: Path | None        # kept directory, or None when removed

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
                timeout: float | None = None, keep_files: bool = False,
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
            status, usage, hwm = _wait(proc, timeout, binary)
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
        # the checker's own peak when sampled; wait4's value (an upper bound) for very short runs
        peak = hwm or int(usage.ru_maxrss)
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


def _hwm_kb(pid: int, binary: str) -> int:
    """VmHWM of ``pid`` once it runs ``binary`` (0 before the exec or when unreadable)."""
    try:
        if os.path.realpath(f"/proc/{pid}/exe") != os.path.realpath(binary):
            return 0
        with open(f"/proc/{pid}/status", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except (OSError, ValueError):
        pass
    return 0


def _wait(proc: subprocess.Popen, timeout: float | None, binary: str):
    """(wait status, rusage, peak KiB seen in /proc) of the child; status None on timeout.

    ``ru_maxrss`` from wait4 also counts the pre-exec copy of this (Python) process, so
    the checker's own high-water mark is sampled from /proc while it runs.
    """
    deadline = None if timeout is None else time.monotonic() + timeout
    delay = 0.002
    hwm = 0
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid == proc.pid:
            return status, usage, hwm
        hwm = max(hwm, _hwm_kb(proc.pid, binary))
        if deadline is not None and time.monotonic() >= deadline:
            return None, None, hwm
        time.sleep(delay)
        delay = min(delay * 2, 0.05)
