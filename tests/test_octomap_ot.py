"""OctoMap .ot (full log-odds per node): the strict reader against the pyoctomap binding (it writes the files
and reads them back, leaf for leaf, at several occupancy thresholds), occupancy_threshold and unknown in a
scenario, bad files (exit 3, one line) and a fuzz of truncations and byte flips."""

from __future__ import annotations

import random
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import cli, need
from voxcegar.core.environment import load_grid
from voxcegar.core.grid import GridError
from voxcegar.core.scenario import ScenarioError, load_scenario
from voxcegar.core.sources.octomap import occupied_at, read_bt, read_ot

RES = 0.1


def _write_map(path: Path, seed: int = 11) -> Path:
    """A small map written by the OctoMap library: hits and misses of varied counts (so log-odds of several
    values, some below and some above 0.5), a pruned 0.4 m block of occupied leaves, two octants of space."""
    pyoctomap = need("pyoctomap")
    t = pyoctomap.OcTree(RES)
    rng = random.Random(seed)
    for _ in range(150):
        p = tuple(rng.uniform(-0.8, 0.8) for _ in range(3))
        hits = rng.randrange(0, 4)
        for i in range(rng.randrange(1, 5)):
            t.updateNode(p, i < hits)
    for x in range(4):
        for y in range(4):
            for z in range(4):
                t.updateNode((1.6 + 0.05 + x * RES, 1.6 + 0.05 + y * RES, 1.6 + 0.05 + z * RES), True)
    t.updateInnerOccupancy()
    assert t.write(str(path))
    return path


def _reference(path: Path, threshold: float) -> set:
    pyoctomap = need("pyoctomap")
    t = pyoctomap.OcTree(RES).read(str(path))
    t.setOccupancyThres(threshold)
    out = set()
    for leaf in t.begin_leafs():
        c = leaf.getCoordinate()
        node = leaf.current_node
        out.add((round(c[0] / (RES / 2)), round(c[1] / (RES / 2)), round(c[2] / (RES / 2)),
                 round(leaf.getSize() / (RES / 2)), bool(t.isNodeOccupied(node)),
                 float(np.float32(node.getLogOdds()))))
    return out


def _ours(tree) -> set:
    centre = ((tree.lo - 32768) + tree.size[:, None] / 2) * tree.res
    return {(round(x / (RES / 2)), round(y / (RES / 2)), round(z / (RES / 2)), round(s * RES / (RES / 2)), bool(o),
             float(v))
            for (x, y, z), s, o, v in zip(centre.tolist(), tree.size.tolist(), tree.occupied.tolist(),
                                          tree.logodds.tolist(), strict=True)}


@pytest.fixture
def ot(tmp_path) -> Path:
    return _write_map(tmp_path / "map.ot")


@pytest.mark.parametrize("threshold", [0.5, 0.7, 0.3, 0.62])
def test_reader_matches_pyoctomap_leaf_for_leaf(ot, threshold):
    """Every leaf (centre, size, log-odds, occupied at the threshold) equals what the library reads."""
    tree = read_ot(ot, threshold)
    ref = _reference(ot, threshold)
    assert len(ref) > 100 and any(s > 2 for _, _, _, s, _, _ in ref)   # a pruned (coarse) leaf is in it
    assert {o for *_, o, _ in ref} == {True, False}
    assert _ours(tree) == ref
    assert tree.nodes == need("pyoctomap").OcTree(RES).read(str(ot)).size()


def test_threshold_is_a_probability_of_the_log_odds():
    l = np.array([-2.0, -0.1, 0.0, 0.1, 0.8472978, 2.0], dtype=np.float32)
    for t in (0.3, 0.5, 0.7):
        p = 1 / (1 + np.exp(-l.astype(float)))
        assert np.array_equal(occupied_at(l, t), p >= t)


def _scenario(tmp_path, ot, extra="", name="s"):
    f = tmp_path / f"{name}.toml"
    f.write_text(f'[environment]\noctomap = "{ot}"\n{extra}\n'
                 f'[robot]\nradius = 0.05\n[motion]\nstep = 0.05\n'
                 f'[[motion.segment]]\nname = "a"\nwaypoints = [[0, 0, 0], [0.1, 0, 0]]\n')
    return f


def test_scenario_threshold_and_unknown(tmp_path, ot):
    """A higher threshold makes fewer voxels SOLID, each one SOLID at the lower threshold too; unknown =
    "solid" adds exactly the voxels no leaf covers."""
    grids = {}
    for t in (0.3, 0.5, 0.7):
        f = _scenario(tmp_path, ot, f'unknown = "free"\noccupancy_threshold = {t}', f"t{t}")
        grids[t], notes = load_grid(load_scenario(f).environment, str(f))
        assert any("probability >=" in n for n in notes)
    assert grids[0.7].occupancy.sum() < grids[0.5].occupancy.sum() < grids[0.3].occupancy.sum()
    assert not (grids[0.7].occupancy & ~grids[0.5].occupancy).any()
    assert not (grids[0.5].occupancy & ~grids[0.3].occupancy).any()
    default, _ = load_grid(load_scenario(_scenario(tmp_path, ot, 'unknown = "free"', "d")).environment)
    assert np.array_equal(default.occupancy, grids[0.5].occupancy)
    # every occupied leaf at 0.5 (as the library says) is SOLID, every free leaf is not
    tree = read_ot(ot)
    g = grids[0.5]
    idx = tree.lo - np.round(g.translate / RES).astype(int) - 32768
    for (x, y, z), s, o in zip(idx.tolist(), tree.size.tolist(), tree.occupied.tolist(), strict=True):
        assert g.occupancy[x:x + s, y:y + s, z:z + s].all() == o and g.occupancy[x:x + s, y:y + s, z:z + s].any() == o
    solid, _ = load_grid(load_scenario(_scenario(tmp_path, ot, "", "u")).environment)   # unknown = "solid"
    covered = np.zeros_like(g.occupancy)
    for (x, y, z), s in zip(idx.tolist(), tree.size.tolist(), strict=True):
        covered[x:x + s, y:y + s, z:z + s] = True
    assert np.array_equal(solid.occupancy, g.occupancy | ~covered)


def test_threshold_errors(tmp_path, ot):
    for bad, words in (("0", "strictly between 0 and 1"), ("1.0", "strictly between 0 and 1"),
                       ('"high"', "number")):
        with pytest.raises(ScenarioError, match=words):
            load_scenario(_scenario(tmp_path, ot, f"occupancy_threshold = {bad}", "e"))
    bt = tmp_path / "m.bt"
    pyoctomap = need("pyoctomap")
    t = pyoctomap.OcTree(RES)
    t.updateNode((0.05, 0.05, 0.05), True)
    assert t.writeBinary(str(bt))
    read_bt(bt)
    with pytest.raises(ScenarioError, match="only for .ot files"):
        load_scenario(_scenario(tmp_path, bt, "occupancy_threshold = 0.6", "b"))


def test_info_reads_ot(ot):
    r = cli("info", ot)
    assert r.returncode == 0, r.stderr
    assert "octomap (.ot)" in r.stdout


def _body(data: bytes) -> int:
    return data.index(b"data\n") + 5


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d[:-1], "truncated"),
    (lambda d: d[:-5], "truncated"),
    (lambda d: d + b"\x00", "trailing data"),
    (lambda d: d.replace(b"size ", b"size 1", 1), "truncated"),
    (lambda d: d.replace(b"# Octomap OcTree file", b"# Octomap OcTree binary file"), "bad header"),
    (lambda d: d.replace(b"id OcTree", b"id ColorOcTree"), "only OcTree"),
    (lambda d: d.replace(b"res 0.1", b"res inf"), "bad header"),
    (lambda d: d[:_body(d)] + struct.pack("<f", float("nan")) + d[_body(d) + 4:], "bad node value"),
    (lambda d: d[:_body(d) + 4] + b"\x00" + d[_body(d) + 5:], "bad node count"),   # the root has no children
])
def test_bad_files_are_exit_3_with_one_line(tmp_path, ot, mutate, words):
    p = tmp_path / "bad.ot"
    p.write_bytes(mutate(ot.read_bytes()))
    r = cli("info", p)
    assert r.returncode == 3, (r.stdout, r.stderr)
    assert r.stderr.count("\n") == 1 and words in r.stderr and str(p) in r.stderr and "Traceback" not in r.stderr


def test_fuzz_truncations_and_byte_flips(tmp_path, ot):
    """Every truncation is an error (no leaf lost silently); every flip is an error or a tree whose leaves
    differ from the original in at most what one node's byte can change; nothing hangs."""
    data = ot.read_bytes()
    rng = random.Random(12)
    body = _body(data)
    ref = read_ot(ot)
    for cut in [rng.randrange(1, len(data)) for _ in range(60)] + [body, body + 1, body + 5, len(data) - 1]:
        p = tmp_path / "cut.ot"
        p.write_bytes(data[:cut])
        with pytest.raises(GridError):
            read_ot(p)
    for i in range(300):
        d = bytearray(data)
        at = rng.randrange(body, len(d)) if i % 3 else rng.randrange(0, body + 10)
        d[at] ^= 1 << rng.randrange(8)
        p = tmp_path / "flip.ot"
        p.write_bytes(bytes(d))
        t0 = time.perf_counter()
        try:
            tree = read_ot(p)
        except GridError as exc:
            assert "\n" not in str(exc)
        else:
            if at >= body and (at - body) % 5 == 4:
                pytest.fail(f"a flipped children byte at {at} kept the node count and went unnoticed")
            # a value flip changes one node's log-odds: the same leaves, at most one differing in occupancy
            if at >= body:
                assert np.array_equal(tree.lo, ref.lo) and np.array_equal(tree.size, ref.size)
                assert np.count_nonzero(tree.occupied != ref.occupied) <= 1
        assert time.perf_counter() - t0 < 5
