"""A third-party environment source (examples/plugins/voxcegar-sphere-source), installed with pip into the
running environment and found through its entry point in the group `voxcegar`, never registered by hand;
used from a scenario file, listed by `voxcegar plugins`, uninstalled afterwards."""

import importlib
import importlib.metadata
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import EXAMPLES
from test_third_party_plugin import pip_installed
from voxcegar.core import plugins
from voxcegar.core.environment import load_grid
from voxcegar.core.result import Verdict
from voxcegar.core.scenario import load_scenario
from workflow import verify

PKG = EXAMPLES / "plugins" / "voxcegar-sphere-source"
DIST, MODULE, NAME = "voxcegar-sphere-source", "voxcegar_sphere_source", "sphere"


@pytest.fixture
def installed(entry_points):
    with pip_installed(PKG, DIST, MODULE, entry_points):
        yield


def _scenario(tmp_path, waypoints, name="s", ball="sphere = [0.8, 0.8, 0.4]\nradius = 0.2\n"):
    f = tmp_path / f"{name}.toml"
    f.write_text('[environment]\nbounds = { min = [0, 0, 0], size = 1.6 }\nresolution = 32\n'
                 f'[[environment.part]]\n{ball}'
                 '[[environment.part]]\nboxes = [{min = [0, 0, 0], max = [1.6, 1.6, 0.05]}]\n'
                 f'[robot]\nradius = 0.04\n[motion]\nstep = 0.02\n'
                 f'[[motion.segment]]\nname = "s"\nwaypoints = {waypoints}\n')
    return f


def test_the_example_declares_an_entry_point_in_the_voxcegar_group():
    text = (PKG / "pyproject.toml").read_text()
    assert "[project.entry-points.voxcegar]" in text and f'{NAME} = "{MODULE}"' in text


@pytest.mark.usefixtures("installed")
def test_installed_source_is_discovered_and_used_from_a_scenario(tmp_path):
    eps = {ep.name: ep.value for ep in importlib.metadata.entry_points(group="voxcegar")}
    assert eps.get(NAME) == MODULE
    assert MODULE not in sys.modules  # nothing imported it by hand
    f = _scenario(tmp_path, [[0.2, 0.8, 0.4], [1.4, 0.8, 0.4]])
    env = load_scenario(f).environment       # parsing asks the plugin manager: entry points load
    cls = plugins.sources()[NAME]
    assert cls.__module__ == MODULE and plugins.pm.get_plugin(NAME) is sys.modules[MODULE]
    assert plugins.origin(cls) == f"source {NAME!r} from {DIST} {importlib.metadata.version(DIST)}"
    grid, notes = load_grid(env, str(f))
    assert any("sphere radius 0.2 m" in n for n in notes)
    # conservative: random points of the ball lie in SOLID voxels; the ball's bounding-box corners do not
    rng = np.random.default_rng(3)
    d = rng.normal(size=(2000, 3))
    pts = np.array([0.8, 0.8, 0.4]) + d / np.linalg.norm(d, axis=1)[:, None] * 0.2 * rng.random((2000, 1)) ** (1 / 3)
    idx = np.floor(pts / grid.voxel_size).astype(int)
    assert grid.occupancy[idx[:, 0], idx[:, 1], idx[:, 2]].all()
    assert not grid.occupancy[int(0.62 / 0.05), int(0.62 / 0.05), int(0.22 / 0.05)]
    hit = verify(f, base=4, max_res=32)
    assert hit.verdict is Verdict.UNSAFE and hit.counterexample.real, hit.reason
    clear = verify(_scenario(tmp_path, [[0.2, 0.2, 1.2], [1.4, 1.4, 1.2]], "c"), base=4, max_res=32)
    assert clear.verdict is Verdict.SAFE, clear.reason
    # units and place apply to the plugin's part like to every source's
    far = [[0.2, 0.2, 1.4], [1.4, 1.4, 1.4]]
    cm, _ = load_grid(load_scenario(_scenario(tmp_path, far, "cm", 'sphere = [80, 80, 40]\nradius = 20\n'
                                                                   'units = "cm"\n')).environment)
    assert np.array_equal(cm.occupancy, grid.occupancy)
    up, _ = load_grid(load_scenario(_scenario(tmp_path, far, "up", 'sphere = [0.8, 0.8, 0.4]\nradius = 0.2\n'
                                                                   'place = { translate = [0, 0, 0.6] }\n')
                                    ).environment)
    ball, moved = grid.occupancy.copy(), up.occupancy.copy()
    ball[:, :, :2] = moved[:, :, :2] = False   # the floor box (z voxels 0 and 1) stays where it is
    assert ball.any() and not moved[:, :, :12].any() and np.array_equal(moved[:, :, 12:], ball[:, :, :20])


@pytest.mark.usefixtures("installed")
def test_cli_lists_the_source_plugin_and_verifies_with_it(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "VOXCEGAR_PLUGINS"}
    cmd = [sys.executable, "-m", "voxcegar.core.cli", "plugins"]
    out = subprocess.run(cmd, capture_output=True, text=True, env={**env, "COLUMNS": "200"}, timeout=120).stdout
    assert f"third-party plugins: {NAME}" in out or f", {NAME}" in out.split("third-party plugins:")[-1]
    hidden = subprocess.run(cmd, capture_output=True, text=True, env={**env, "COLUMNS": "200",
                                                                      "VOXCEGAR_PLUGINS": ""}, timeout=120).stdout
    assert "third-party plugins" not in hidden or NAME not in hidden.split("third-party plugins:")[-1]
    f = _scenario(tmp_path, [[0.2, 0.8, 0.4], [1.4, 0.8, 0.4]])
    code = subprocess.run([sys.executable, "-m", "voxcegar.core.cli", "verify", str(f), "--max", "32", "--quiet"],
                          capture_output=True, text=True, env=env, timeout=300)
    assert code.returncode == 1, code.stderr  # UNSAFE, through the source found by its entry point
    off = subprocess.run([sys.executable, "-m", "voxcegar.core.cli", "verify", str(f), "--max", "32", "--quiet"],
                         capture_output=True, text=True, env={**env, "VOXCEGAR_PLUGINS": ""}, timeout=300)
    assert off.returncode == 3 and "sphere" in off.stderr   # without the plugin the key is unknown
