"""OctoMap .bt: the strict reader against the pyoctomap binding, the README's reference values, the corridor
of geb079 at the map's own resolution, bad files (exit 3, one line) and a fuzz of the reader."""

from __future__ import annotations

import random
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import cli, need
from voxcegar.core.environment import load_grid
from voxcegar.core.grid import GridError
from voxcegar.core.result import Verdict
from voxcegar.core.scenario import load_scenario
from voxcegar.core.sources.octomap import read_bt
from workflow import verify

# the corridor of geb079 (found in the map: a 3 x 3 voxel tube free of occupied leaves along x)
CORRIDOR = [[-5.0, 0.2, 1.24], [25.0, 0.2, 1.24]]


@pytest.fixture
def geb(shared_data) -> Path:
    return shared_data / "octomap" / "geb079.bt"


def test_reader_matches_the_readme(geb):
    tree = read_bt(geb)
    assert tree.nodes == 532566 and len(tree.lo) == 428144 and int(tree.occupied.sum()) == 143729
    assert tree.res == 0.08
    lo = (tree.lo - 32768) * tree.res
    hi = (tree.lo + tree.size[:, None] - 32768) * tree.res
    np.testing.assert_allclose(lo.min(axis=0), [-8.00, -7.52, -0.32], atol=1e-9)
    np.testing.assert_allclose(hi.max(axis=0), [30.96, 7.44, 2.80], atol=1e-9)


def test_reader_matches_pyoctomap_leaf_for_leaf(geb):
    """Every leaf (centre, size, occupied) equals what the OctoMap library itself reads."""
    pyoctomap = need("pyoctomap")
    t = pyoctomap.OcTree(0.1)
    assert t.readBinary(str(geb))
    ref = set()
    for leaf in t.begin_leafs():
        c = leaf.getCoordinate()
        ref.add((round(c[0] / 0.04), round(c[1] / 0.04), round(c[2] / 0.04), round(leaf.getSize() / 0.04),
                 bool(t.isNodeOccupied(leaf))))
    tree = read_bt(geb)
    centre = ((tree.lo - 32768) + tree.size[:, None] / 2) * tree.res
    ours = {(round(x / 0.04), round(y / 0.04), round(z / 0.04), round(s * 0.08 / 0.04), bool(o))
            for (x, y, z), s, o in zip(centre.tolist(), tree.size.tolist(), tree.occupied.tolist(), strict=True)}
    assert len(ref) == 428144
    assert ours == ref


def _scenario(tmp_path, geb, unknown, name):
    f = tmp_path / f"{name}.toml"
    f.write_text(f'[environment]\noctomap = "{geb}"\nunknown = "{unknown}"\n'
                 f'[robot]\nradius = 0.06\n[motion]\nstep = 0.05\n'
                 f'[[motion.segment]]\nname = "corridor"\nwaypoints = {CORRIDOR}\n')
    return f


@pytest.mark.slow
def test_corridor_is_safe_with_unknown_free_and_blocked_with_unknown_solid(tmp_path, geb):
    free = _scenario(tmp_path, geb, "free", "free")
    grid, notes = load_grid(load_scenario(free).environment, str(free))
    assert grid.resolution == 512 and grid.voxel_size == pytest.approx(0.08)  # the map's own resolution
    out = verify(free, base=4, max_res=512)
    assert out.verdict is Verdict.SAFE, out.reason
    solid = _scenario(tmp_path, geb, "solid", "solid")
    out = verify(solid, base=4, max_res=512)
    assert out.verdict is Verdict.UNSAFE and out.counterexample.real


def _bad(tmp_path, name, data: bytes) -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d[:len(d) - 1001], "truncated"),
    (lambda d: d[:len(d) - 1000], "truncated"),
    (lambda d: d.replace(b"size 532566", b"size 532567"), "bad node count"),
    (lambda d: d.replace(b"# Octomap OcTree binary file", b"# Octomap OcTree file"), "bad header"),
    (lambda d: d.replace(b"res 0.08", b"res nan"), "bad header"),
    (lambda d: d.replace(b"id OcTree", b"id ColorOcTree"), "only OcTree"),
    (lambda d: d + b"\x00\x00", "trailing data"),
])
def test_bad_files_are_exit_3_with_one_line(tmp_path, geb, mutate, words):
    p = _bad(tmp_path, "bad.bt", mutate(geb.read_bytes()))
    r = cli("info", p)
    assert r.returncode == 3, r.stderr
    assert r.stderr.count("\n") == 1 and words in r.stderr and str(p) in r.stderr and "Traceback" not in r.stderr


def test_fuzz_truncations_and_byte_flips(tmp_path, geb):
    """Every mutation is a GridError or a tree; a truncation is always an error (no leaf lost silently);
    nothing hangs (each read well under a second or two)."""
    data = geb.read_bytes()
    rng = random.Random(11)
    body = data.index(b"data\n") + 5
    cuts = [rng.randrange(1, len(data)) for _ in range(25)] + [body, body + 1, len(data) - 2]
    for cut in cuts:
        p = _bad(tmp_path, "cut.bt", data[:cut])
        with pytest.raises(GridError):
            read_bt(p)
    ref = read_bt(geb)
    for i in range(40):
        d = bytearray(data)
        at = rng.randrange(0, len(d)) if i % 2 else rng.randrange(0, body + 20)
        d[at] ^= 1 << rng.randrange(8)
        p = _bad(tmp_path, "flip.bt", bytes(d))
        t0 = time.perf_counter()
        try:
            tree = read_bt(p)
        except GridError as exc:
            assert "\n" not in str(exc)
        else:
            # a flip that leaves a valid tree changes one node's code (free <-> occupied <-> unknown) without
            # changing the node count: at most the 8 children of one record differ
            assert abs(len(tree.lo) - len(ref.lo)) <= 8
        assert time.perf_counter() - t0 < 10


def test_octomap_part_placed_in_a_composition(tmp_path, geb):
    """An OctoMap as a part, on the common lattice: its SOLID voxels land where the single form has them."""
    single, _ = load_grid(load_scenario(_scenario(tmp_path, geb, "free", "s")).environment)
    f = tmp_path / "c.toml"
    t = single.translate.tolist()
    f.write_text(f'[environment]\nbounds = {{min = {t}, size = {single.scale}}}\nresolution = 512\n'
                 f'[[environment.part]]\noctomap = "{geb}"\nunknown = "free"\n'
                 f'[robot]\nradius = 0.06\n[motion]\nstep = 0.05\n'
                 f'[[motion.segment]]\nname = "c"\nwaypoints = {CORRIDOR}\n')
    comp, _ = load_grid(load_scenario(f).environment, str(f))
    assert np.array_equal(comp.occupancy, single.occupancy)
