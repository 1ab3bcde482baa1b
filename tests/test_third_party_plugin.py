"""The worked third-party example (examples/plugins/voxcegar-whole-trace), installed with pip into the
running environment and found through its entry point in the group `voxcegar`, never registered by hand."""

import contextlib
import importlib
import importlib.metadata
import os
import subprocess
import sys
from collections.abc import Iterator

import pytest

from conftest import EXAMPLES, missing
from voxcegar.core import plugins
from voxcegar.core.result import Verdict
from workflow import verify

PKG = EXAMPLES / "plugins" / "voxcegar-whole-trace"
DIST, MODULE, NAME = "voxcegar-whole-trace", "voxcegar_whole_trace", "whole-trace"
COLLISION = EXAMPLES / "pick_and_place" / "collision.toml"
NETWORK = ("No matching distribution", "Could not find a version", "NewConnectionError", "Network is unreachable",
           "Temporary failure in name resolution")


def _pip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pip", "--disable-pip-version-check", *args],
                          capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)


def _can_build_offline() -> bool:
    """setuptools builds a wheel without build isolation when it has bdist_wheel (>= 70.1, or `wheel`)."""
    try:
        v = tuple(int(x) for x in importlib.metadata.version("setuptools").split(".")[:2])
    except importlib.metadata.PackageNotFoundError:
        return False
    try:
        importlib.metadata.version("wheel")
        return True
    except importlib.metadata.PackageNotFoundError:
        return v >= (70, 1)


def _uninstall(dist: str = DIST, module: str = MODULE) -> None:
    _pip("uninstall", "-y", dist)
    sys.modules.pop(module, None)
    importlib.invalidate_caches()


@contextlib.contextmanager
def pip_installed(pkg, dist: str, module: str, entry_points) -> Iterator[None]:
    """pip-install an example package (offline when the environment can build it; else pip builds it in
    isolation, fetching setuptools from the configured index), let the plugin manager load entry points again
    (conftest turns them off for every other test), and undo both. No network: a skip, a failure under CI."""
    _uninstall(dist, module)  # a leftover from an interrupted run
    args = ["install", "--no-deps", "--no-input", str(pkg)]
    p = _pip(*args[:1], "--no-build-isolation", *args[1:]) if _can_build_offline() else _pip(*args)
    if p.returncode != 0:
        tail = "\n".join((p.stdout + p.stderr).strip().splitlines()[-15:])
        if any(n in tail for n in NETWORK):
            missing(f"pip could not fetch the build backend for {dist}: {tail.splitlines()[-1]}")
        pytest.fail(f"pip install {pkg} failed:\n{tail}")
    importlib.invalidate_caches()
    entry_points()  # every installed entry point, read again at the next lookup
    try:
        yield
    finally:
        plugins.reset()
        _uninstall(dist, module)


@pytest.fixture
def installed(entry_points):
    with pip_installed(PKG, DIST, MODULE, entry_points):
        yield


def test_the_example_declares_an_entry_point_in_the_voxcegar_group():
    text = (PKG / "pyproject.toml").read_text()
    assert "[project.entry-points.voxcegar]" in text and f'{NAME} = "{MODULE}"' in text


@pytest.mark.slow  # pip install + two runs at Max 128: about 10 s
@pytest.mark.usefixtures("installed")
def test_installed_plugin_is_discovered_and_runs_the_loop():
    eps = {ep.name: ep.value for ep in importlib.metadata.entry_points(group="voxcegar")}
    assert eps.get(NAME) == MODULE
    assert MODULE not in sys.modules  # nothing imported it by hand
    table = plugins.refiners()  # triggers load_plugins(): built-ins + entry points
    assert NAME in table
    cls = table[NAME]
    assert cls.__module__ == MODULE
    assert plugins.pm.get_plugin(NAME) is sys.modules[MODULE]  # registered under its entry-point name
    assert any(dist.metadata["Name"] == DIST for _plugin, dist in plugins.pm.list_plugin_distinfo())
    version = importlib.metadata.version(DIST)
    assert plugins.origin(cls) == f"strategy {NAME!r} from {DIST} {version}"

    ref = verify(COLLISION, base=4, max_res=128)
    o = verify(COLLISION, base=4, max_res=128, refine=NAME)
    assert o.verdict is Verdict.UNSAFE, o.reason
    assert (o.counterexample.length, o.counterexample.pose) == (ref.counterexample.length, ref.counterexample.pose)
    assert o.real_voxel == ref.real_voxel
    assert len(o.iterations) <= 0.7 * len(ref.iterations)
    assert any(len(it.refined) > 1 for it in o.iterations)


@pytest.mark.usefixtures("installed")
def test_cli_lists_the_plugin_and_the_allow_list_can_hide_it():
    env = {k: v for k, v in os.environ.items() if k != "VOXCEGAR_PLUGINS"}
    cmd = [sys.executable, "-m", "voxcegar.core.cli", "plugins"]
    out = subprocess.run(cmd, capture_output=True, text=True, env={**env, "COLUMNS": "200"}, timeout=120).stdout
    assert NAME in out and f"third-party plugins: {NAME}" in out
    hidden = subprocess.run(cmd, capture_output=True, text=True, env={**env, "COLUMNS": "200",
                                                                      "VOXCEGAR_PLUGINS": ""}, timeout=120).stdout
    assert NAME not in hidden
    code = subprocess.run([sys.executable, "-m", "voxcegar.core.cli", "verify", str(COLLISION), "--max", "32",
                           "--refine", NAME, "--quiet"], capture_output=True, text=True, env=env, timeout=300)
    assert code.returncode == 1, code.stderr  # UNSAFE, through the strategy found by its entry point
