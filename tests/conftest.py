import importlib
import os
import sys
import subprocess
import pathlib

import pytest

# The developer's installed entry points never leak into the tests: no third-party plugin loads unless a test
# asks for it (`entry_points` below). Set before any test module can ask the plugin manager for a plugin, and
# inherited by every subprocess the tests start.
os.environ["VOXCEGAR_PLUGINS"] = ""

SHARED = pathlib.Path(__file__).resolve().parents[1].parent / "shared"
EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"
EXE = pathlib.Path(sys.executable).parent / "voxcegar"
EXTRAS = {"distributed": "dask", "dask": "dask", "cvc5": "cvc5", "trimesh": "mesh", "matplotlib": "figures",
          "plyfile": "pointcloud", "lzf": "pointcloud", "pyoctomap": "test", "pypcd4": "test"}


def under_ci() -> bool:
    """`.ci/run` installs every optional part: there, a missing one is a failure, not a skip."""
    return os.environ.get("CI") == "true"


def missing(reason: str) -> None:
    """Skip with the reason; under CI fail with it."""
    if under_ci():
        pytest.fail(f"under CI (CI=true) every optional part .ci/run installs must be present: {reason}",
                    pytrace=False)
    pytest.skip(reason, allow_module_level=True)


def need(module: str):
    """Import an optional third-party module (dask, cvc5, trimesh, matplotlib...) or skip with the reason;
    under CI a missing one fails. Never for voxcegar's own modules: those must import."""
    if module.split(".")[0] == "voxcegar":
        raise ValueError(f"need({module!r}): the project's own modules are not optional; import them")
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        why = str(exc)
    extra = EXTRAS.get(module.split(".")[0])
    hint = f" (pip install 'voxcegar[{extra}]')" if extra else ""
    missing(f"{module} is not installed{hint}: {why}")


@pytest.fixture
def shared_data() -> pathlib.Path:
    """../shared/data, or a skip with the reason when the checkout has no ../shared beside it (a failure under CI)."""
    d = SHARED / "data"
    if not d.is_dir():
        missing(f"third-party test data not found at {d} (../shared is absent)")
    return d


@pytest.fixture
def entry_points(monkeypatch):
    """Let this test load installed entry-point plugins: after ``entry_points()`` the next plugin lookup loads
    all of them, after ``entry_points("a,b")`` only those; the manager forgets them afterwards."""
    from voxcegar.core import plugins

    def load(allow=None):
        if allow is None:
            monkeypatch.delenv("VOXCEGAR_PLUGINS", raising=False)
        else:
            monkeypatch.setenv("VOXCEGAR_PLUGINS", allow)
        plugins.reset()

    yield load
    monkeypatch.undo()
    plugins.reset()


def backend_names() -> list[str]:
    from voxcegar.core import plugins
    return sorted(plugins.backends())


def require_backend(name: str):
    """The backend class, or a skip with its reason; under CI a missing backend fails."""
    from voxcegar.core import plugins
    cls = plugins.backends()[name]
    ok, why = cls.availability()
    if not ok:
        if under_ci() and name in ("nusmv", "bmc", "explicit"):
            pytest.fail(f"backend {name} must be available under CI: {why}")
        pytest.skip(f"backend {name} not available: {why}")
    return cls


def cli(*args, cwd=None, env=None, timeout=300):
    """``voxcegar ARGS`` as a user runs it: the installed command in its own process, no shell, no stdin,
    a time limit (the module when the command is not installed)."""
    cmd = [str(EXE)] if EXE.exists() else [sys.executable, "-m", "voxcegar.core.cli"]
    return subprocess.run(cmd + [str(a) for a in args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=timeout, stdin=subprocess.DEVNULL)
