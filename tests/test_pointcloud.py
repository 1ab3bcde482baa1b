"""Point clouds: the strict PCD/PLY/XYZ readers against pypcd4/plyfile and the shared scan's README values,
margin and unknown = "solid" ray casting on a synthetic cloud, bad files (exit 3, one line), fuzz."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from conftest import cli, need
from voxcegar.core.environment import load_grid
from voxcegar.core.grid import GridError
from voxcegar.core.scenario import load_scenario
from voxcegar.core.sources.pointcloud import read_cloud, read_pcd


@pytest.fixture
def scan(shared_data) -> Path:
    return shared_data / "pointclouds" / "table_scene_mug_stereo_textured.pcd"


def test_shared_scan_matches_the_readme_and_pypcd4(scan):
    cl = read_pcd(scan)
    assert cl.total == 307200 and len(cl.points) == 209280 and cl.skipped == 307200 - 209280
    np.testing.assert_allclose(cl.points.min(axis=0), [-0.456, -0.511, 0.690], atol=1e-3)
    np.testing.assert_allclose(cl.points.max(axis=0), [0.715, 0.179, 2.593], atol=1e-3)
    pypcd4 = need("pypcd4")
    ref = pypcd4.PointCloud.from_path(scan).numpy(("x", "y", "z")).astype(np.float64)
    ref = ref[np.all(np.isfinite(ref), axis=1)]
    assert np.array_equal(ref, cl.points)


@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
def test_pcd_written_by_pypcd4_reads_back(tmp_path, encoding):
    pypcd4 = need("pypcd4")
    pts = np.random.default_rng(1).random((500, 3)).astype(np.float32)
    pts[7] = np.nan
    pc = pypcd4.PointCloud.from_xyz_points(pts)
    p = tmp_path / "c.pcd"
    pc.save(p, encoding=pypcd4.Encoding(encoding))
    cl = read_pcd(p)
    ref = np.delete(pts, 7, axis=0).astype(np.float64)
    assert cl.skipped == 1 and cl.points.shape == ref.shape
    # ascii holds the decimals pypcd4 printed (8 significant digits); binary the float32 bits
    np.testing.assert_allclose(cl.points, ref, rtol=0, atol=0 if encoding != "ascii" else 1e-7)


def test_ply_and_xyz(tmp_path):
    plyfile = need("plyfile")
    pts = np.array([(0.1, 0.2, 0.3), (1.0, np.inf, 0.0), (0.4, 0.5, 0.6)], dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    plyfile.PlyData([plyfile.PlyElement.describe(pts, "vertex")]).write(str(tmp_path / "c.ply"))
    cl = read_cloud(tmp_path / "c.ply")
    assert cl.skipped == 1 and len(cl.points) == 2
    (tmp_path / "c.xyz").write_text("# comment\n0 0 0\n1 2 3\nnan 1 1\n")
    cl = read_cloud(tmp_path / "c.xyz")
    assert cl.skipped == 1 and cl.points.tolist() == [[0, 0, 0], [1, 2, 3]]


def _scenario(tmp_path, env):
    f = tmp_path / "s.toml"
    f.write_text(env + '[robot]\nradius = 0.01\n[motion]\nstep = 0.1\n'
                       '[[motion.segment]]\nname = "s"\nwaypoints = [[0.05, 0.05, 0.05], [0.05, 0.05, 0.15]]\n')
    return f


def test_margin_and_unknown_solid_ray_casting(tmp_path):
    """A wall of points at x = 0.75 seen from (0.05, y, z) in a 8^3 grid of 0.1 m voxels... every voxel between
    the sensor and the wall is seen free, the wall's voxels and everything behind it SOLID."""
    ys = np.linspace(0.01, 0.79, 60)
    wall = [(0.75, y, z) for y in ys for z in ys]
    (tmp_path / "w.xyz").write_text("\n".join(f"{x} {y} {z}" for x, y, z in wall) + "\n")
    base = ('[environment]\nbounds = {min = [0, 0, 0], size = 0.8}\nresolution = 8\n'
            '[[environment.part]]\npointcloud = "w.xyz"\nmargin = 0\n')
    free, _ = load_grid(load_scenario(_scenario(tmp_path, base)).environment)
    assert free.occupancy[7].all() and not free.occupancy[:7].any()   # x index 7 is [0.7, 0.8]
    solid, notes = load_grid(load_scenario(_scenario(tmp_path, base + 'unknown = "solid"\norigin = [0.05, 0.4, 0.4]\n')).environment)
    assert solid.occupancy[7].all()            # the wall
    assert not solid.occupancy[1:7, 4, 4].any()  # in front of it, on the sensor's axis: seen free
    # a voxel no ray enters (behind the sensor, x = 0 plane corners) stays SOLID
    assert solid.occupancy[0, 0, 0] and solid.occupancy[0, 7, 7]
    # margin: a point in the middle of voxel 3 with margin 0.06 reaches voxels 2 and 4
    (tmp_path / "p.xyz").write_text("0.35 0.35 0.35\n")
    m, _ = load_grid(load_scenario(_scenario(tmp_path, base.replace("w.xyz", "p.xyz").replace("margin = 0", "margin = 0.06"))).environment)
    assert m.occupancy[2:5, 2:5, 2:5].all() and m.solid == 27


def test_bad_pcd_files_are_exit_3_one_line(tmp_path, scan):
    data = scan.read_bytes()
    body = data.index(b"binary_compressed\n") + len(b"binary_compressed\n")
    cases = {
        "truncated": data[:body + 1000],
        "wrong counts": data.replace(b"POINTS 307200", b"POINTS 307201"),
        "bad PCD header": data.replace(b"FIELDS x y z rgba", b"FIELDS x y z"),
        "does not decompress": data[:body + 8] + bytes(len(data) - body - 8),
    }
    for words, d in cases.items():
        p = tmp_path / "bad.pcd"
        p.write_bytes(d)
        r = cli("info", p)
        assert r.returncode == 3 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, (words, r.stderr)
        assert words in r.stderr, (words, r.stderr)


@pytest.mark.parametrize("kind", ["pcd_binary", "pcd_ascii", "ply", "xyz"])
def test_fuzz_readers(tmp_path, kind):
    """Truncations and byte flips: a GridError (one line) or a cloud; a truncated binary file is always an
    error (no point lost silently); a truncated text file loses no point silently either (or it errors)."""
    rng = random.Random(5)
    pts = np.random.default_rng(2).random((200, 3)).astype(np.float32)
    p = tmp_path / ("c.ply" if kind == "ply" else "c.xyz" if kind == "xyz" else "c.pcd")
    if kind.startswith("pcd"):
        pypcd4 = need("pypcd4")
        pypcd4.PointCloud.from_xyz_points(pts).save(p, encoding=pypcd4.Encoding(kind[4:]))
    elif kind == "ply":
        plyfile = need("plyfile")
        v = np.array([tuple(r) for r in pts], dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
        plyfile.PlyData([plyfile.PlyElement.describe(v, "vertex")]).write(str(p))
    else:
        p.write_text("\n".join(" ".join(repr(float(c)) for c in r) for r in pts) + "\n")
    data = p.read_bytes()
    n = len(read_cloud(p).points)
    for i in range(60):
        d = bytearray(data)
        truncated = i % 2 == 0
        if truncated:
            d = d[:rng.randrange(1, len(d) - 1)]
        else:
            d[rng.randrange(len(d))] ^= 1 << rng.randrange(8)
        q = tmp_path / ("f" + p.suffix)
        q.write_bytes(bytes(d))
        try:
            cl = read_cloud(q)
        except GridError as exc:
            assert "\n" not in str(exc)
            continue
        if truncated and kind in ("pcd_binary", "ply"):
            pytest.fail(f"truncated {kind} file at {len(d)} bytes read without an error")
        if not truncated and kind in ("pcd_binary", "ply"):
            assert len(cl.points) == n, "a flipped bit that reads must not drop points silently"
        if truncated:
            # text: only a cut just after a newline is undetectable (XYZ holds no count; PCD ascii does)
            assert kind == "xyz" and bytes(d).endswith(b"\n"), (kind, len(d))
