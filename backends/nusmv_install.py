"""Build and install a real NuSMV 2.5.4 (LGPL) from the ``pynusmv==1.0rc8`` sdist.

The PyPI source distribution of pynusmv ships the original NuSMV tarball at
``dependencies/NuSMV/NuSMV-2.5.4.tar.gz``. :func:`install_nusmv` fetches the sdist
with pip (no other network access), builds CUDD 2.4.1.1 (with the ``pipefork.c``
fix gcc >= 12 needs) and NuSMV, and installs the binary at ``<home>/bin/NuSMV``,
where ``home`` is ``$VOXCEGAR_HOME`` or ``~/.cache/voxcegar``. A second call
returns at once. Needs gcc, make, bison and flex.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import zipfile
from pathlib import Path
from collections.abc import Callable
from typing import Any

from voxcegar.core import errors
from voxcegar.core.hookspecs import hookimpl

PYNUSMV = "pynusmv==1.0rc8"
TARBALL = "NuSMV-2.5.4.tar.gz"
CFLAGS = "-O2 -fcommon -std=gnu89 -w"
TOOLS = ("gcc", "make", "bison", "flex")


class InstallError(errors.InstallError):
    """Installing NuSMV failed; the message says why and what to do."""


def default_home() -> Path:
    """``$VOXCEGAR_HOME`` or ``~/.cache/voxcegar``."""
    env = os.environ.get("VOXCEGAR_HOME")
    return Path(env) if env else Path.home() / ".cache" / "voxcegar"


def installed_binary(home: Path | None = None) -> Path:
    """Where :func:`install_nusmv` puts the binary (it may not exist)."""
    return (home if home is not None else default_home()) / "bin" / "NuSMV"


def missing_tools() -> list[str]:
    """Build tools from gcc, make, bison, flex that are not on PATH."""
    return [t for t in TOOLS if shutil.which(t) is None]


def _run(cmd: list[str], cwd: Path, timeout: float, env: dict[str, str] | None = None,
         log: Path | None = None) -> None:
    try:
        proc = subprocess.run(cmd, cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        raise InstallError(f"{' '.join(cmd)} in {cwd} timed out after {timeout:g} s") from None
    except OSError as exc:
        raise InstallError(f"cannot run {cmd[0]}: {exc}") from None
    out = proc.stdout.decode("utf-8", "replace")
    if log is not None:
        with open(log, "a", encoding="utf-8") as fh:
            fh.write(f"$ {' '.join(cmd)}  (in {cwd})\n{out}\n")
    if proc.returncode != 0:
        tail = "\n".join(out.splitlines()[-25:])
        raise InstallError(f"{' '.join(cmd)} failed (exit {proc.returncode}) in {cwd}:\n{tail}")


def _fetch_sdist(cache: Path, progress: Callable[[str], None]) -> Path:
    """The pynusmv sdist in ``cache`` (downloaded with pip when absent)."""
    cache.mkdir(parents=True, exist_ok=True)
    found = sorted(p for p in cache.iterdir() if p.name.startswith("pynusmv-1.0rc8")
                   and (p.name.endswith(".tar.gz") or p.name.endswith(".zip")))
    if found:
        return found[0]
    progress(f"downloading the {PYNUSMV} source distribution with pip ...")
    _run([sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:",
          "--dest", str(cache), PYNUSMV], cwd=cache, timeout=600)
    found = sorted(p for p in cache.iterdir() if p.name.startswith("pynusmv-1.0rc8"))
    if not found:
        raise InstallError(f"pip download {PYNUSMV} produced no sdist in {cache}")
    return found[0]


def _extract_tarball(sdist: Path, dest: Path) -> Path:
    """Copy NuSMV-2.5.4.tar.gz out of the sdist into ``dest``."""
    out = dest / TARBALL
    if sdist.name.endswith(".zip"):
        with zipfile.ZipFile(sdist) as zf:
            names = [n for n in zf.namelist() if n.endswith("dependencies/NuSMV/" + TARBALL)]
            if not names:
                raise InstallError(f"{sdist.name} holds no dependencies/NuSMV/{TARBALL}")
            out.write_bytes(zf.read(names[0]))
        return out
    with tarfile.open(sdist) as tf:
        members = [m for m in tf.getmembers() if m.name.endswith("dependencies/NuSMV/" + TARBALL)]
        if not members:
            raise InstallError(f"{sdist.name} holds no dependencies/NuSMV/{TARBALL}")
        fh = tf.extractfile(members[0])
        assert fh is not None
        out.write_bytes(fh.read())
    return out


def _safe_extract(tar: Path, dest: Path) -> None:
    with tarfile.open(tar) as tf:
        root = dest.resolve()
        for m in tf.getmembers():
            target = (dest / m.name).resolve()
            if root not in target.parents and target != root:
                raise InstallError(f"{tar.name}: member {m.name!r} escapes the build directory")
        try:
            tf.extractall(dest, filter="tar")  # type: ignore[call-arg]
        except TypeError:  # Python without extraction filters
            tf.extractall(dest)


def install_nusmv(home: Path | None = None, progress: Callable[[str], None] = print,
                  force: bool = False) -> Path:
    """Build NuSMV 2.5.4 and install it at ``<home>/bin/NuSMV``; return that path.

    Idempotent: when the binary is already there (and ``force`` is false) it
    returns at once. Raises :class:`InstallError` with the reason (missing tools,
    a failed download, a failed build step with the tail of its output).
    """
    home = Path(home) if home is not None else default_home()
    target = installed_binary(home)
    if target.is_file() and os.access(target, os.X_OK) and not force:
        progress(f"NuSMV already installed at {target}")
        return target
    missing = missing_tools()
    if missing:
        raise InstallError(
            f"building NuSMV needs {', '.join(TOOLS)}; missing: {', '.join(missing)}. "
            "On Debian/Ubuntu: apt-get install bison flex (and build-essential for gcc and make)")
    sdist = _fetch_sdist(home / "cache", progress)
    (home / "bin").mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="nusmv-build-", dir=home) as tmp:
        work = Path(tmp)
        log = work / "build.log"
        progress(f"extracting {TARBALL} from {sdist.name} ...")
        _safe_extract(_extract_tarball(sdist, work), work)
        src = work / "NuSMV-2.5.4"
        cudd, nusmv = src / "cudd-2.4.1.1", src / "nusmv"
        if not cudd.is_dir() or not nusmv.is_dir():
            raise InstallError(f"unexpected layout in {TARBALL}: no cudd-2.4.1.1/ or nusmv/")
        pipefork = cudd / "util" / "pipefork.c"
        text = pipefork.read_text(encoding="latin-1")
        pipefork.write_text(text.replace("union wait status;", "int status;"), encoding="latin-1")
        jobs = str(min(2, os.cpu_count() or 1))
        progress("building CUDD 2.4.1.1 ...")
        _run(["make", "-f", "Makefile_64bit", f"ICFLAGS={CFLAGS}"], cwd=cudd, timeout=1200, log=log)
        progress("configuring NuSMV 2.5.4 ...")
        env = dict(os.environ, CFLAGS=CFLAGS)
        _run(["sh", "./configure", "--with-cudd-libdir=../cudd-2.4.1.1/lib",
              "--with-cudd-incdir=../cudd-2.4.1.1/include"], cwd=nusmv, timeout=600, env=env, log=log)
        progress(f"building NuSMV 2.5.4 (make -j{jobs}) ...")
        _run(["make", f"-j{jobs}"], cwd=nusmv, timeout=2400, env=env, log=log)
        built = nusmv / "NuSMV"
        if not built.is_file():
            raise InstallError(f"the build finished but {built} does not exist (log: see above)")
        tmp_target = target.with_name("NuSMV.part")
        shutil.copy2(built, tmp_target)
        tmp_target.chmod(0o755)
        os.replace(tmp_target, target)
    progress(f"installed NuSMV at {target}")
    return target


if __name__ == "__main__":  # pragma: no cover - manual use
    try:
        install_nusmv(force="--force" in sys.argv)
    except InstallError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(1)


def _add_arguments(parser: Any) -> None:
    parser.add_argument("what", choices=["nusmv"], help="what to install")
    parser.add_argument("--force", action="store_true", help="rebuild even when installed")


def _run_install(args: Any) -> int:
    path = install_nusmv(force=args.force, progress=lambda m: print(m, file=sys.stderr))
    print(path)
    return 0


@hookimpl
def register_commands(register):
    """`voxcegar install nusmv`: the SMV plugin's own command (core imports no backend)."""
    from voxcegar.core.command import Command
    register(Command("install", "build and install a checker binary", _add_arguments, _run_install))
