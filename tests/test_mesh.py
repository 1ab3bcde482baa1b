"""Mesh environments: conservative voxelisation, units, interior fill, the scenario keys, the command line."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from voxcegar.core import mesh as meshmod
from voxcegar.core.environment import load_grid
from voxcegar.core.grid import GridError, VoxelGrid
from voxcegar.core.mesh import interior_voxels, surface_voxels, voxelize_mesh
from voxcegar.core.scenario import ScenarioError, load_scenario
from conftest import cli

MESHES = ("1002_tray_bottom.STL", "box.STL", "featuretype.STL", "teapot.stl")


@pytest.fixture
def tm():
    """trimesh, or a skip with the reason (a failure under CI, which installs the mesh extra)."""
    from conftest import need
    return need("trimesh")


@pytest.fixture
def meshes(shared_data):
    return shared_data / "meshes"


# --- brute-force conservativeness ----------------------------------------------------------------

def surface_points(tri: np.ndarray, n: int, rng) -> np.ndarray:
    """(F, 3, 3) -> points on the triangles: uniform by area, plus every vertex and points on every edge."""
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    p = area / area.sum() if area.sum() > 0 else None
    t = rng.choice(len(tri), n, p=p)
    a, b = rng.random(n), rng.random(n)
    flip = a + b > 1
    a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
    inner = tri[t, 0] + a[:, None] * (tri[t, 1] - tri[t, 0]) + b[:, None] * (tri[t, 2] - tri[t, 0])
    s = rng.random((len(tri), 1))
    edges = [tri[:, i] + s * (tri[:, (i + 1) % 3] - tri[:, i]) for i in range(3)]
    return np.concatenate([inner, tri.reshape(-1, 3), *edges])


def missed(grid, pts: np.ndarray) -> int:
    """How many points touch a closed voxel (inside the grid) that is not SOLID."""
    u = (pts - grid.translate) / grid.voxel_size
    n = grid.resolution
    lo, hi = np.ceil(u - 1).astype(int), np.floor(u).astype(int)  # a point on a boundary touches both voxels
    bad = np.zeros(len(pts), dtype=bool)
    for corner in range(8):
        idx = np.where([(corner >> a) & 1 for a in range(3)], hi, lo)
        ok = np.all((idx >= 0) & (idx < n), axis=1)
        i = idx[ok]
        bad[np.flatnonzero(ok)[~grid.occupancy[i[:, 0], i[:, 1], i[:, 2]]]] = True
    return int(bad.sum())


def file_triangles(tm, path, units="m") -> np.ndarray:
    return np.asarray(tm.load(str(path), force="mesh", process=False).triangles, dtype=float) * meshmod.UNITS[units]


@pytest.mark.parametrize("name, units, res", [("1002_tray_bottom.STL", "mm", 128), ("box.STL", "m", 64),
                                              ("featuretype.STL", "m", 128), ("teapot.stl", "mm", 64)])
def test_every_surface_point_of_the_real_meshes_is_in_a_solid_voxel(tm, meshes, name, units, res):
    rng = np.random.default_rng(1)
    tri = file_triangles(tm, meshes / name, units)
    pts = surface_points(tri, 200_000, rng)
    grid, _ = voxelize_mesh(meshes / name, units, res, fill=False)
    assert missed(grid, pts) == 0
    # bounds cutting through the mesh: what is inside the cube is still covered
    lo, hi = tri.reshape(-1, 3).min(0), tri.reshape(-1, 3).max(0)
    part, notes = voxelize_mesh(meshes / name, units, 32, bounds_min=lo + 0.3 * (hi - lo),
                                bounds_size=0.5 * float((hi - lo).max()))
    assert missed(part, pts) == 0 and any(n.startswith("warning:") and "outside" in n for n in notes)


def random_mesh(rng, k: int) -> np.ndarray:
    """k triangles in voxel units of an 8^3 grid: generic, tiny, huge, degenerate, and on voxel boundaries."""
    kinds = []
    for _ in range(k):
        c = rng.uniform(-1, 9, 3)
        kind = rng.integers(5)
        if kind == 0:
            t = c + rng.normal(0, 2, (3, 3))
        elif kind == 1:
            t = c + rng.normal(0, 1e-3, (3, 3))
        elif kind == 2:
            t = c + rng.normal(0, 8, (3, 3))
        elif kind == 3:  # a segment or a point
            d = rng.normal(0, 2, 3)
            t = np.stack([c, c + d, c + d * rng.integers(0, 2)])
        else:  # vertices on the voxel lattice (faces and edges on voxel boundaries)
            t = np.round(c + rng.normal(0, 2, (3, 3)))
        kinds.append(t)
    return np.array(kinds)


def test_every_surface_point_of_small_random_meshes_is_in_a_solid_voxel():
    rng = np.random.default_rng(7)
    for trial in range(300):
        tri = random_mesh(rng, int(rng.integers(1, 6)))
        occ = surface_voxels(tri, 8)
        grid = VoxelGrid(occ, np.zeros(3), 8.0)
        assert missed(grid, surface_points(tri, 3000, rng)) == 0, (trial, tri.tolist())


def test_random_meshes_through_files_and_formats(tm, tmp_path):
    rng = np.random.default_rng(3)
    for i, ext in enumerate(["stl", "obj", "ply", "stl"]):
        tri = random_mesh(rng, 20) * 0.05 + [0.1, -0.2, 0.3]  # metres
        tri = tri[np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) > 1e-9]
        f = tmp_path / f"m{i}.{ext}"
        tm.Trimesh(tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3), process=False).export(f)
        exact = file_triangles(tm, f)  # as stored (binary STL is float32)
        for res in (8, 32):
            grid, _ = voxelize_mesh(f, "m", res)
            assert missed(grid, surface_points(exact, 20_000, rng)) == 0, (f, res)


def test_axis_aligned_cube_is_exact_and_inclusive_on_boundaries(tm, tmp_path):
    f = tmp_path / "cube.stl"
    # voxel units = metres here (bounds min 0, size 8, resolution 8): a cube strictly inside voxels 1..5
    tm.creation.box(extents=[4.5, 4.5, 4.5], transform=tm.transformations.translation_matrix([3.5] * 3)).export(f)
    grid, _ = voxelize_mesh(f, "m", 8, (0.0, 0.0, 0.0), 8.0, fill=False)
    assert grid.solid == 5 ** 3 - 3 ** 3 and grid.occupancy[1:6, 1:6, 1:6].sum() == grid.solid
    assert voxelize_mesh(f, "m", 8, (0.0, 0.0, 0.0), 8.0)[0].solid == 5 ** 3
    # faces exactly on voxel boundaries (x = 1 and x = 6) touch the voxels on both sides
    tm.creation.box(extents=[5.0] * 3, transform=tm.transformations.translation_matrix([3.5] * 3)).export(f)
    grid, _ = voxelize_mesh(f, "m", 8, (0.0, 0.0, 0.0), 8.0)
    assert grid.solid == 7 ** 3 and grid.occupancy[0:7, 0:7, 0:7].all()


# --- units and the real files --------------------------------------------------------------------

@pytest.mark.usefixtures("tm")
def test_tray_in_millimetres_is_a_14_inch_plate(meshes):
    # 1002_tray_bottom.STL (ASCII, mm): bounding box [0, 0, -355.6] .. [355.6, 3.175, 0] mm, i.e. in metres a
    # 0.3556 m (14 in) square plate 3.175 mm (1/8 in) thick in the x-z plane: a plausible fixture
    grid, notes = voxelize_mesh(meshes / "1002_tray_bottom.STL", "mm", 128)
    assert "[0, 0, -0.3556] .. [0.3556, 0.003175, 0] m" in notes[0]
    assert grid.scale == pytest.approx(0.3556 * 128 / 126)  # cube-ified, one voxel of padding
    idx = np.argwhere(grid.occupancy)
    lo = grid.translate + idx.min(0) * grid.voxel_size
    hi = grid.translate + (idx.max(0) + 1) * grid.voxel_size
    assert np.all(lo <= [0, 0, -0.3556]) and np.all(hi >= [0.3556, 0.003175, 0])
    assert np.all(lo >= np.array([0, 0, -0.3556]) - grid.voxel_size - 1e-9)
    assert np.all(hi <= np.array([0.3556, 0.003175, 0]) + grid.voxel_size + 1e-9)
    inch, _ = voxelize_mesh(meshes / "1002_tray_bottom.STL", "inch", 128)
    cm, _ = voxelize_mesh(meshes / "1002_tray_bottom.STL", "cm", 128)
    assert inch.scale == pytest.approx(grid.scale * 25.4) and cm.scale == pytest.approx(grid.scale * 10)
    np.testing.assert_array_equal(inch.occupancy, grid.occupancy)  # scaling the mesh and the cube together


@pytest.mark.parametrize("name", MESHES)
@pytest.mark.usefixtures("tm")
def test_real_meshes_load(meshes, name):
    grid, notes = voxelize_mesh(meshes / name, "mm", 32)
    assert grid.resolution == 32 and grid.solid > 0
    assert any(("watertight: interior filled" in n) != (name == "teapot.stl") for n in notes)


def ref_inside(tri: np.ndarray, pts: np.ndarray, rng) -> np.ndarray:
    """Independent reference: parity of crossings along a random direction (Moeller-Trumbore, float)."""
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pv = np.cross(d, e2)
    det = (e1 * pv).sum(1)
    inv = 1 / np.where(det == 0, np.inf, det)
    out = np.zeros(len(pts), dtype=bool)
    for k, p in enumerate(pts):
        s = p - v0
        u = (s * pv).sum(1) * inv
        qv = np.cross(s, e1)
        v = (qv @ d) * inv
        t = (qv * e2).sum(1) * inv
        out[k] = np.count_nonzero((u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (det != 0)) % 2 == 1
    return out


@pytest.mark.parametrize("name, res", [("box.STL", 128), ("featuretype.STL", 64)])
def test_fill_agrees_with_an_independent_ray_test(tm, meshes, name, res):
    rng = np.random.default_rng(5)
    grid, _ = voxelize_mesh(meshes / name, "m", res)
    tri = file_triangles(tm, meshes / name)
    surf = surface_voxels((tri - grid.translate) / grid.voxel_size, res)
    # voxels the surface does not touch: 700 the fill marked, 700 it left free
    filled, free = np.argwhere(grid.occupancy & ~surf), np.argwhere(~grid.occupancy)
    sel = np.concatenate([filled[rng.choice(len(filled), 700, replace=False)],
                          free[rng.choice(len(free), 700, replace=False)]])
    inside = ref_inside(tri, grid.translate + (sel + 0.5) * grid.voxel_size, rng)
    np.testing.assert_array_equal(grid.occupancy[sel[:, 0], sel[:, 1], sel[:, 2]], inside)


def test_watertight_box_fills_to_its_volume(tm, meshes):
    m = tm.load(str(meshes / "box.STL"), force="mesh")
    V, A = m.volume, m.area  # 16.08 m^3 (a thin-walled box with openings), 293.8 m^2
    grid, notes = voxelize_mesh(meshes / "box.STL", "m", 128)
    vs = grid.voxel_size
    surface_only, _ = voxelize_mesh(meshes / "box.STL", "m", 128, fill=False)
    assert grid.solid > surface_only.solid and any("interior filled" in n for n in notes)
    # conservative: at least the volume; at most one voxel layer over the surface more
    assert V <= grid.solid * vs ** 3 <= V + A * vs
    # the centres found inside estimate the volume to within half a voxel layer
    centres = interior_voxels((np.asarray(m.triangles) - grid.translate) / vs, 128)
    assert abs(centres.sum() * vs ** 3 - V) <= A * vs / 2


@pytest.mark.usefixtures("tm")
def test_open_mesh_is_not_filled(meshes):
    grid, notes = voxelize_mesh(meshes / "teapot.stl", "mm", 64)
    assert any("not watertight" in n for n in notes)
    assert grid.solid == voxelize_mesh(meshes / "teapot.stl", "mm", 64, fill=False)[0].solid


# --- errors --------------------------------------------------------------------------------------

def grid_error(*args, **kw) -> str:
    with pytest.raises(GridError) as ei:
        voxelize_mesh(*args, **kw)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(str(args[0]) + ": "), msg
    return msg


@pytest.mark.usefixtures("tm")
def test_errors_are_one_line_naming_the_file(tmp_path, meshes):
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"\x00garbage" * 3)
    assert "cannot read as a mesh" in grid_error(bad, "m", 8) or "empty mesh" in grid_error(bad, "m", 8)
    empty = tmp_path / "empty.stl"
    empty.write_text("solid nothing\nendsolid nothing\n")
    assert re.search("empty mesh|cannot read", grid_error(empty, "m", 8))
    odd = tmp_path / "cell.xyz123"
    odd.write_text("1 2 3\n")
    assert "cannot read as a mesh" in grid_error(odd, "m", 8)
    assert "no such file" in grid_error(tmp_path / "nope.stl", "m", 8)
    box = meshes / "box.STL"
    assert "units = 'ft': unknown; use one of m, mm, cm, inch" in grid_error(box, "ft", 8)
    assert "entirely outside the bounds" in grid_error(box, "m", 8, (100.0, 0.0, 0.0), 1.0)
    assert "power of two" in grid_error(box, "m", 12)


def test_missing_trimesh_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "trimesh", None)  # import trimesh -> ImportError
    f = tmp_path / "a.stl"
    f.write_text("solid a\nendsolid a\n")
    assert "pip install 'voxcegar[mesh]'" in grid_error(f, "m", 8)


# --- scenario keys --------------------------------------------------------------------------------

SCENARIO = """name = "mesh cell"
[environment]
{env}
[robot]
radius = {radius}
[motion]
step = {step}
[[motion.segment]]
name = "move"
waypoints = [{a}, {b}]
"""


def write_scenario(tmp_path: Path, env: str, a="[0.0, 0.0, 0.0]", b="[0.1, 0.0, 0.0]", radius=0.04, step=0.01,
                   name="s.toml") -> Path:
    (tmp_path / "cell.stl").write_text("solid a\nendsolid a\n")  # the parser only checks that it exists
    p = tmp_path / name
    p.write_text(SCENARIO.format(env=env, a=a, b=b, radius=radius, step=step))
    return p


def test_mesh_environment_parses_with_defaults(tmp_path):
    env = load_scenario(write_scenario(tmp_path, 'mesh = "cell.stl"\nresolution = 64')).environment
    assert (env.kind, env.path, env.units, env.resolution, env.fill) == \
           ("mesh", (tmp_path / "cell.stl").resolve(), "m", 64, True)
    assert env.bounds_min is None and env.bounds_size is None
    env = load_scenario(write_scenario(
        tmp_path, 'mesh = "cell.stl"\nunits = "mm"\nresolution = 2\nfill = false\n'
                  'bounds = {min = [0, -1, 0.5], size = 2}')).environment
    assert (env.units, env.resolution, env.fill, env.bounds_min, env.bounds_size) == \
           ("mm", 2, False, (0.0, -1.0, 0.5), 2.0)
    assert set(meshmod.UNITS) == {"m", "mm", "cm", "inch"}


@pytest.mark.parametrize("env, key, value, match", [
    ('mesh = "cell.stl"\nresolution = 64\nunits = "ft"', "environment.units", "'ft'",
     "unknown unit; allowed: m, mm, cm, inch"),
    ('mesh = "cell.stl"\nresolution = 64\nunits = 1', "environment.units", "1", "must be a string, got int"),
    ('mesh = "cell.stl"', "environment.resolution", None, "missing"),
    ('mesh = "cell.stl"\nresolution = 48', "environment.resolution", "48", "power of two"),
    ('mesh = "cell.stl"\nresolution = 2', "environment.resolution", "2", "at least 4 without environment.bounds"),
    ('mesh = "cell.stl"\nresolution = 64\nfill = 1', "environment.fill", "1", "must be true or false, got int"),
    ('mesh = "cell.stl"\nresolution = 64\nbounds = {min = [0, 0, 0], size = -1}', "environment.bounds.size",
     "-1", "must be positive"),
    ('mesh = "cell.stl"\nresolution = 64\nbounds = {min = [0, 0, 0]}', "environment.bounds.size", None, "missing"),
    ('mesh = "cell.stl"\nresolution = 64\nbounds = {min = [0, 0], size = 1}', "environment.bounds.min",
     "[0, 0]", "3 coordinates"),
    ('mesh = "cell.stl"\nresolution = 64\nbounds = {min = [0, 0, 0], size = 1, max = 2}',
     "environment.bounds.max", "2", "unknown key"),
    ('mesh = "cell.stl"\nresolution = 64\ntranslate = [0, 0, 0]', "environment.translate", "[0, 0, 0]",
     "unknown key for a mesh environment; allowed: mesh, units, resolution, bounds, fill"),
    ('mesh = "nope.stl"\nresolution = 64', "environment.mesh", "'nope.stl'", "file not found"),
    ('mesh = ""\nresolution = 64', "environment.mesh", "''", "non-empty"),
    ('mesh = "cell.stl"\nbinvox = "cell.stl"\nresolution = 64', "environment", None, "two environments"),
    ('binvox = "cell.stl"\nunits = "ft"', "environment.units", "'ft'", "unknown unit"),
])
def test_mesh_keys_are_strict(tmp_path, env, key, value, match):
    p = write_scenario(tmp_path, env)
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(str(p) + ": ") and ei.value.key == key
    if value is not None:
        assert f"{key} = {value}" in msg, msg
    assert re.search(match, msg), msg


@pytest.mark.usefixtures("tm")
def test_load_grid_dispatches_to_the_mesh(tmp_path, meshes):
    env = f'mesh = "{meshes / "featuretype.STL"}"\nunits = "cm"\nresolution = 16'
    grid, notes = load_grid(load_scenario(write_scenario(tmp_path, env)).environment)
    assert grid.resolution == 16 and grid.scale == pytest.approx(0.05 * 16 / 14)
    assert all(n.startswith(str((meshes / "featuretype.STL").resolve()) + ": ") for n in notes)


# --- the command line ------------------------------------------------------------------------------

def one_line_error(p) -> str:
    assert p.returncode == 3, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    lines = [l for l in p.stderr.strip().splitlines() if not l.startswith("voxcegar: warning")]
    assert len(lines) == 1, p.stderr
    return lines[0]


# box.STL (taken as metres): a thin-walled box with openings, x -0.73..6.52, y 1.84..6.34, z 4.43..8.18
BOX_ENV = 'mesh = "{path}"\nresolution = 32\nbounds = {{min = [-1.0, 0.0, 2.5], size = 8.0}}'


@pytest.mark.parametrize("a, b, verdict, code", [
    ("[2.9, 4.09, 3.0]", "[2.9, 4.09, 9.0]", "UNSAFE", 1),  # up through the bottom and the top
    ("[2.9, 0.9, 3.0]", "[2.9, 0.9, 9.0]", "SAFE", 0),  # the same, 0.9 m beside the box
    ("[2.9, 4.09, 5.5]", "[2.9, 4.09, 7.0]", "SAFE", 0),  # inside the hollow: the fill keeps it free
])
@pytest.mark.usefixtures("tm")
def test_verify_a_mesh_scenario(tmp_path, meshes, a, b, verdict, code):
    f = write_scenario(tmp_path, BOX_ENV.format(path=meshes / "box.STL"), a=a, b=b, radius=0.1, step=0.05)
    out = tmp_path / "r.json"
    p = cli("verify", f, "--backend", "explicit", "--base", 4, "--quiet", "--json", out)
    assert p.returncode == code, p.stdout + p.stderr
    assert p.stdout.startswith(verdict)
    r = json.loads(out.read_text())
    assert r["max"] == 32 and any("watertight: interior filled" in n for n in r["notes"])


@pytest.mark.usefixtures("tm")
def test_cli_errors_are_one_line_exit_3(tmp_path, meshes):
    box = meshes / "box.STL"
    msg = one_line_error(cli("verify", write_scenario(tmp_path, BOX_ENV.format(path=box) + '\nunits = "yd"')))
    assert "environment.units = 'yd'" in msg
    far = f'mesh = "{box}"\nresolution = 32\nbounds = {{min = [100.0, 0.0, 0.0], size = 1.0}}'
    assert "entirely outside the bounds" in one_line_error(cli("verify", write_scenario(tmp_path, far)))
    (tmp_path / "junk.stl").write_bytes(b"\x01\x02junk")
    msg = one_line_error(cli("verify", write_scenario(tmp_path, 'mesh = "junk.stl"\nresolution = 8')))
    assert "junk.stl" in msg and re.search("cannot read as a mesh|empty mesh", msg)
    msg = one_line_error(cli("verify", write_scenario(tmp_path, 'mesh = "cell.stl"\nresolution = 8')))
    assert "cell.stl" in msg and re.search("empty mesh|cannot read", msg)


def test_cli_without_trimesh_says_how_to_install(tmp_path, meshes):
    f = write_scenario(tmp_path, BOX_ENV.format(path=meshes / "box.STL"))
    code = ("import sys; sys.modules['trimesh'] = None\n"
            "from voxcegar.core.cli import main\n"
            f"sys.exit(main(['verify', {str(f)!r}]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "pip install 'voxcegar[mesh]'" in one_line_error(p)


def test_overlapping_closed_bodies_fill_their_overlap(tmp_path):
    """Parity alone would call the overlap of two boxes outside; the winding rule keeps it SOLID."""
    from conftest import need
    trimesh = need("trimesh")
    from voxcegar.core.mesh import voxelize_mesh
    a = trimesh.creation.box(extents=(0.6, 0.6, 0.6))
    b = trimesh.creation.box(extents=(0.6, 0.6, 0.6))
    b.apply_translation((0.3, 0.0, 0.0))
    both = trimesh.util.concatenate([a, b])
    f = tmp_path / "two.stl"
    both.export(f)
    grid, _ = voxelize_mesh(f, "m", 32, bounds_min=(-0.5, -0.5, -0.5), bounds_size=1.2, fill=True)
    c = np.floor((np.array([0.15, 0.0, 0.0]) - grid.translate) / grid.voxel_size).astype(int)
    assert grid.occupancy[tuple(c)], "the centre of the overlap must be SOLID"


@pytest.mark.usefixtures("tm")
def test_open_mesh_warning_reaches_the_user(tmp_path, meshes):
    """A mesh whose inside cannot be filled is a warning on stderr (and an error under --strict)."""
    env = f'mesh = "{meshes / "teapot.stl"}"\nunits = "mm"\nresolution = 16'
    f = write_scenario(tmp_path, env)
    from voxcegar.core.environment import split_warnings
    _, warnings = split_warnings(load_grid(load_scenario(f).environment)[1])
    assert any("not watertight" in w and "teapot.stl" in w for w in warnings)
