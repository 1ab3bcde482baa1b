"""Bad or oversized environments are refused by the CLI: exit 3, one line, nothing large allocated first.

Each case runs ``voxcegar verify`` in a fresh process. Peak memory is the child's maximum resident set
(``ru_maxrss`` of RUSAGE_CHILDREN, read by a small wrapper whose only child is the command).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import EXE


ROBOT = """
[robot]
radius = 0.05
[motion]
step = 0.05
[[motion.segment]]
name = "s"
waypoints = [[0.2, 0.2, 0.2], [0.3, 0.3, 0.3]]
"""

_WRAPPER = """
import json, resource, subprocess, sys
r = subprocess.run(sys.argv[1:], capture_output=True, text=True)
print(json.dumps({"rc": r.returncode, "stdout": r.stdout, "stderr": r.stderr,
                  "maxrss_kb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}))
"""


def run_verify(scen: Path, *args: str, gb: str | None = None) -> dict:
    env = dict(os.environ)
    env.pop("VOXCEGAR_GRID_MEMORY_GB", None)
    if gb is not None:
        env["VOXCEGAR_GRID_MEMORY_GB"] = gb
    out = subprocess.run([sys.executable, "-c", _WRAPPER, str(EXE), "verify", str(scen), "--quiet", *args],
                         capture_output=True, text=True, env=env, timeout=300)
    return json.loads(out.stdout)


def scenario(tmp_path: Path, env: str, name: str = "s") -> Path:
    f = tmp_path / f"{name}.toml"
    f.write_text(f'name = "{name}"\n[environment]\n{env}\n{ROBOT}')
    return f


def assert_refused(r: dict, *parts: str, peak_mb: float = 400) -> str:
    """Exit 3, exactly one line on stderr containing every part, no traceback or numpy warning, small peak."""
    lines = r["stderr"].splitlines()
    assert r["rc"] == 3, r
    assert len(lines) == 1, r["stderr"]
    for p in parts:
        assert p in lines[0], (p, lines[0])
    assert "Traceback" not in r["stderr"] and "Warning" not in r["stderr"]
    assert r["maxrss_kb"] / 1024 < peak_mb, f"peak RSS {r['maxrss_kb'] / 1024:.0f} MB before refusing"
    return lines[0]


def binvox_file(path: Path, scale: bytes, dim: int = 2) -> Path:
    n = dim ** 3
    data = bytes((0, 255)) * (n // 255) + (bytes((0, n % 255)) if n % 255 else b"")
    path.write_bytes(b"#binvox 1\ndim %d %d %d\ntranslate 0 0 0\nscale %s\ndata\n" % (dim, dim, dim, scale) + data)
    return path


# --- binvox -------------------------------------------------------------------------------------

def test_binvox_subnormal_scale_is_refused(tmp_path):
    f = binvox_file(tmp_path / "tiny.binvox", b"1e-320")
    line = assert_refused(run_verify(scenario(tmp_path, 'binvox = "tiny.binvox"')), str(f), "'scale' 1e-320",
                          "voxel size")
    assert "internal error" not in line


def test_binvox_python_number_syntax_is_refused(tmp_path):
    f = binvox_file(tmp_path / "u.binvox", b"1_0")
    assert_refused(run_verify(scenario(tmp_path, 'binvox = "u.binvox"')), str(f), "'scale'", "'1_0'")


# --- npy ----------------------------------------------------------------------------------------

def test_npy_padded_beyond_the_budget_is_refused_before_allocating(tmp_path):
    """1 x 1 x 1100 pads to 2048^3 (8 GiB): refused from the header, peak far below the grid."""
    np.save(tmp_path / "line.npy", np.ones((1, 1, 1100), dtype=bool))
    scen = scenario(tmp_path, 'npy = "line.npy"\ntranslate = [0, 0, 0]\nvoxel_size = 0.001')
    line = assert_refused(run_verify(scen), str(tmp_path / "line.npy"), "(1, 1, 1100)", "2048^3", "8 GiB",
                          "4 GiB", "VOXCEGAR_GRID_MEMORY_GB")
    assert "padded" in line


def test_npy_integer_array_is_refused_from_its_header(tmp_path):
    """A 300^3 int8 file (26 MiB, padded to 512^3: 154 MiB) under a 0.03 GiB budget: the data is never loaded."""
    arr = np.lib.format.open_memmap(tmp_path / "big.npy", mode="w+", dtype=np.int8, shape=(300, 300, 300))
    arr[:] = 1
    del arr
    scen = scenario(tmp_path, 'npy = "big.npy"\ntranslate = [0, 0, 0]\nvoxel_size = 0.001')
    assert_refused(run_verify(scen, gb="0.03"), str(tmp_path / "big.npy"), "(300, 300, 300)", "512^3",
                   peak_mb=150)


def test_npy_tiny_voxel_size_is_refused(tmp_path):
    np.save(tmp_path / "g.npy", np.ones((2, 2, 2), dtype=bool))
    scen = scenario(tmp_path, 'npy = "g.npy"\ntranslate = [0, 0, 0]\nvoxel_size = 1e-320')
    assert_refused(run_verify(scen), str(tmp_path / "g.npy"), "environment.voxel_size = 1e-320", "voxel size")


# --- boxes and meshes at resolutions beyond the budget --------------------------------------------

BOXES = 'boxes = [{min = [0.4, 0.4, 0.0], max = [0.6, 0.6, 0.5]}]\nbounds = {min = [0, 0, 0], size = 1.0}\n'


@pytest.mark.parametrize("res, size", [(2048, "8 GiB"), (4096, "64 GiB")])
def test_boxes_at_a_huge_resolution_are_refused(tmp_path, res, size):
    scen = scenario(tmp_path, BOXES + f"resolution = {res}")
    assert_refused(run_verify(scen), f"environment: resolution = {res}", f"{res}^3", size, "4 GiB")


@pytest.mark.parametrize("res, size", [(2048, "8.1 GiB"), (4096, "64.1 GiB")])  # the grid + 100 MiB work space
def test_mesh_at_a_huge_resolution_is_refused(tmp_path, res, size):
    from conftest import need
    need("trimesh")
    (tmp_path / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    scen = scenario(tmp_path, f'mesh = "tri.obj"\nresolution = {res}')
    assert_refused(run_verify(scen), str(tmp_path / "tri.obj"), f"resolution = {res}", f"{res}^3", size)


# --- derived arrays under a small budget -----------------------------------------------------------

def _grid64(tmp_path: Path) -> Path:
    occ = np.zeros((64, 64, 64), dtype=bool)
    occ[30:34, 30:34, :40] = True
    np.save(tmp_path / "g64.npy", occ)
    return scenario(tmp_path, 'npy = "g64.npy"\ntranslate = [0, 0, 0]\nvoxel_size = 0.015625')


def test_budget_admits_the_grid_but_not_the_pooling(tmp_path):
    """64^3 (256 KiB) fits 0.0003 GiB (315 KiB); pooling it to 32^3 needs the grid, the output and a slab."""
    scen = _grid64(tmp_path)
    assert run_verify(scen, "--max", "64", "--base", "64", gb="0.0006")["rc"] in (0, 1)
    assert_refused(run_verify(scen, "--max", "32", gb="0.0003"), "verify.max = 32", "pooling the 64^3 grid",
                   "VOXCEGAR_GRID_MEMORY_GB")


def test_budget_admits_the_grid_but_not_the_abstraction(tmp_path):
    """Base 2 under Max 64: the pyramid and split bitmaps (levels 2..32) and a pooling slab on top of the grid."""
    scen = _grid64(tmp_path)
    assert_refused(run_verify(scen, "--max", "64", "--base", "2", gb="0.0005"),
                   "the abstraction of the 64^3 Max grid", "VOXCEGAR_GRID_MEMORY_GB")


def test_a_bad_budget_variable_is_one_line(tmp_path):
    scen = _grid64(tmp_path)
    assert_refused(run_verify(scen, gb="lots"), "VOXCEGAR_GRID_MEMORY_GB = 'lots'")
    assert_refused(run_verify(scen, gb="inf"), "VOXCEGAR_GRID_MEMORY_GB = 'inf'")
