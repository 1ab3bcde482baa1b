"""Strict binvox reader/writer: real third-party files, round trips, and every refusal."""

from __future__ import annotations

import pathlib
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra import numpy as hnp

from voxcegar.core.binvox import read_binvox, write_binvox
from voxcegar.core.grid import GridError, VoxelGrid

# ---------------------------------------------------------------- reference decoder
# An independent decoder following binvox-rw-py's documented convention
# (read_as_3d_array with fix_coords): decode the runs in stored order, reshape to
# dims, then swapaxes(1, 2) to get [x, y, z]. Deliberately naive and separate from
# the code under test.


def ref_decode(data: bytes, dims: list[int]) -> np.ndarray:
    raw = np.frombuffer(data, dtype=np.uint8)
    values, counts = raw[::2], raw[1::2]
    return np.swapaxes(np.repeat(values, counts).astype(bool).reshape(dims), 1, 2)


def ref_read(path: pathlib.Path) -> tuple[np.ndarray, list[float], float]:
    """binvox-rw-py's fixed-order header parse (magic, dim, translate, scale, data)."""
    with open(path, "rb") as fp:
        assert fp.readline().strip().startswith(b"#binvox")
        dims = [int(i) for i in fp.readline().strip().split(b" ")[1:]]
        translate = [float(i) for i in fp.readline().strip().split(b" ")[1:]]
        scale = [float(i) for i in fp.readline().strip().split(b" ")[1:]][0]
        assert fp.readline().strip() == b"data"
        return ref_decode(fp.read(), dims), translate, scale


def data_section(path: pathlib.Path) -> bytes:
    return path.read_bytes().split(b"\ndata\n", 1)[1]


def runs_of(values: np.ndarray, max_run: int = 255) -> bytes:
    """Naive RLE of a flat uint8 array in stored order, splitting runs at ``max_run``."""
    out = bytearray()
    i, n = 0, values.size
    while i < n:
        j = i
        while j < n and values[j] == values[i] and j - i < max_run:
            j += 1
        out += bytes((int(values[i]), j - i))
        i = j
    return bytes(out)


HEADER = b"#binvox 1\ndim 2 2 2\ntranslate 0 0 0\nscale 1\ndata\n"


def craft(tmp_path: pathlib.Path, name: str, content: bytes) -> pathlib.Path:
    p = tmp_path / f"{name}.binvox"
    p.write_bytes(content)
    return p


# ---------------------------------------------------------------- real files

REAL = [  # README table: file, dims, translate, scale, solid
    ("chair.binvox", 32, [0.0, 0.0, 0.0], 41.133, 1002),
    ("r2n2_model.binvox", 32, [-0.150323, -0.15502, -0.450968], 0.901936, 1104),
    ("chair_model.binvox", 32, [-0.265511, -0.331878, -0.263364], 0.663756, 1932),
]


@pytest.mark.parametrize("name,dim,translate,scale,solid", REAL)
def test_real_files(shared_data, tmp_path, name, dim, translate, scale, solid):
    path = shared_data / "binvox" / name
    grid, note = read_binvox(path)
    assert note == ""
    assert grid.occupancy.shape == (dim, dim, dim)
    assert grid.translate.tolist() == translate
    assert grid.scale == scale
    assert grid.solid == solid
    # Same voxels as the binvox-rw-py convention (data only: chair_model's header
    # is the torture test that the naive fixed-order parse cannot read).
    np.testing.assert_array_equal(grid.occupancy, ref_decode(data_section(path), [dim] * 3))
    # Our encoder reproduces the binvox tool's runs byte for byte.
    out = tmp_path / "again.binvox"
    write_binvox(grid, out)
    assert data_section(out) == data_section(path)


def test_real_file_matches_reference_header(shared_data):
    path = shared_data / "binvox" / "r2n2_model.binvox"
    occ, translate, scale = ref_read(path)
    grid, _ = read_binvox(path)
    np.testing.assert_array_equal(grid.occupancy, occ)
    assert grid.translate.tolist() == translate and grid.scale == scale


def test_result_is_a_view_not_a_copy(shared_data):
    grid, _ = read_binvox(shared_data / "binvox" / "chair.binvox")
    assert not grid.occupancy.flags.owndata  # transposed view of the decoded stored order


# ---------------------------------------------------------------- header tolerance


def test_torture_header_crafted(tmp_path):
    occ = np.zeros((2, 2, 2), dtype=bool)
    occ[1, 0, 1] = True  # stored index x*4 + z*2 + y = 6
    stored = np.zeros(8, dtype=np.uint8)
    stored[6] = 1
    content = (b"  #binvox\t1   # a comment on the magic line\r\n\r\n# comment\n"
               b"\tscale   2.5e-1 #value comment\r\n"
               b"   \t\n"
               b"translate\t-1e-3  2\t3.5   \n"
               b"dim 2\t2   2 # last\n"
               b"data\n") + runs_of(stored)
    grid, note = read_binvox(craft(tmp_path, "torture", content))
    assert note == ""
    np.testing.assert_array_equal(grid.occupancy, occ)
    assert grid.translate.tolist() == [-1e-3, 2.0, 3.5]
    assert grid.scale == 0.25


# ---------------------------------------------------------------- round trips


@st.composite
def grids(draw) -> VoxelGrid:
    n = draw(st.sampled_from([1, 2, 4, 8, 16]))
    occ = draw(hnp.arrays(np.bool_, (n, n, n)))
    if draw(st.booleans()):  # a box, for long runs (16^3 rows of 4096 > 255)
        lo = draw(st.tuples(*[st.integers(0, n - 1)] * 3))
        hi = draw(st.tuples(*[st.integers(0, n)] * 3))
        occ[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] = draw(st.booleans())
    if draw(st.booleans()):
        occ = occ.transpose(draw(st.permutations([0, 1, 2])))  # non-contiguous input
    # any float the supported frames admit (grid.check_frame: |translate| <= 1e9 m, voxel >= 1e-9 m)
    finite = st.floats(min_value=-1e9, max_value=1e9)
    translate = draw(st.lists(finite, min_size=3, max_size=3))
    scale = draw(st.floats(min_value=1e-9 * n, max_value=1e9))
    return VoxelGrid(occ, np.array(translate), scale)


@settings(max_examples=80, deadline=None)
@given(grid=grids())
def test_round_trip_property(tmp_path_factory, grid):
    path = tmp_path_factory.mktemp("rt") / "g.binvox"
    write_binvox(grid, path)
    back, note = read_binvox(path)
    assert note == ""
    np.testing.assert_array_equal(back.occupancy, grid.occupancy)
    assert back.translate.tolist() == grid.translate.tolist()  # bit-exact floats
    assert back.scale == grid.scale
    # The binvox-rw-py convention reads our file the same.
    occ, translate, scale = ref_read(path)
    np.testing.assert_array_equal(occ, grid.occupancy)
    assert translate == grid.translate.tolist() and scale == grid.scale
    # Valid runs, and a rewrite is byte-identical.
    data = np.frombuffer(data_section(path), dtype=np.uint8)
    counts = data[1::2]
    assert counts.min() >= 1 and counts.max() <= 255 and set(data[0::2].tolist()) <= {0, 1}
    again = path.with_name("again.binvox")
    write_binvox(back, again)
    assert again.read_bytes() == path.read_bytes()


def test_writer_standard_header_and_run_split(tmp_path):
    grid = VoxelGrid(np.zeros((16, 16, 16), dtype=bool), [0.5, -2.0, 0.1], 3.0)
    path = tmp_path / "empty.binvox"
    write_binvox(grid, path)
    content = path.read_bytes()
    assert content.startswith(b"#binvox 1\ndim 16 16 16\ntranslate 0.5 -2.0 0.1\nscale 3.0\ndata\n")
    # 4096 free voxels = 16 runs of 255 + one of 16
    assert data_section(path) == bytes((0, 255)) * 16 + bytes((0, 16))


@settings(max_examples=40, deadline=None)
@given(values=hnp.arrays(np.uint8, (64,), elements=st.sampled_from([0, 0, 1, 7, 255])),
       max_run=st.integers(1, 255))
def test_version2_crafted(tmp_path_factory, values, max_run):
    """v2: every value 1..255 is SOLID; runs split anywhere (not only at 255) decode the same."""
    path = tmp_path_factory.mktemp("v2") / "v2.binvox"
    path.write_bytes(b"#binvox 2\ndim 4 4 4\ntranslate 1 2 3\nscale 4\ndata\n" + runs_of(values, max_run))
    grid, note = read_binvox(path)
    assert note == ""
    expected = np.swapaxes((values != 0).reshape(4, 4, 4), 1, 2)
    np.testing.assert_array_equal(grid.occupancy, expected)
    np.testing.assert_array_equal(grid.occupancy, ref_read(path)[0])
    assert grid.translate.tolist() == [1.0, 2.0, 3.0] and grid.scale == 4.0


def test_non_pow2_is_padded(tmp_path):
    rng = np.random.default_rng(0)
    stored = (rng.random(27) < 0.5).astype(np.uint8)
    path = craft(tmp_path, "dim3", b"#binvox 1\ndim 3 3 3\ntranslate 1 2 3\nscale 0.3\ndata\n"
                 + runs_of(stored))
    grid, note = read_binvox(path)
    assert note == "padded 3^3 to 4^3 with free voxels"
    assert grid.resolution == 4
    assert grid.translate.tolist() == [1.0, 2.0, 3.0]
    assert grid.scale == pytest.approx(0.4) and grid.voxel_size == pytest.approx(0.1)
    np.testing.assert_array_equal(grid.occupancy[:3, :3, :3], np.swapaxes(stored.reshape(3, 3, 3) != 0, 1, 2))
    assert grid.solid == int(stored.sum())  # padding is free


# ---------------------------------------------------------------- refusals

R8 = bytes((0, 8))  # 8 free voxels: valid data for dim 2 2 2
BAD = [  # name, content, text the one-line message must contain
    ("truncated", HEADER + bytes((0, 5)), "truncated data: runs cover 5 of 8"),
    ("truncated_empty", HEADER, "truncated data: runs cover 0 of 8"),
    ("overflow", HEADER + bytes((0, 8, 1, 1)), "runs overflow the dims"),
    ("overflow_huge", HEADER + bytes((0, 1)) * 50, "runs overflow the dims"),
    ("odd_bytes", HEADER + bytes((0, 8, 0)), "odd data byte count 3"),
    ("zero_count", HEADER + bytes((0, 4, 1, 0, 0, 4)), "zero run count in run 1"),
    ("v1_value", HEADER + bytes((2, 8)), "version 1 value 2"),
    ("no_dim", b"#binvox 1\ntranslate 0 0 0\nscale 1\ndata\n" + R8, "missing 'dim'"),
    ("no_translate", b"#binvox 1\ndim 2 2 2\nscale 1\ndata\n" + R8, "missing 'translate'"),
    ("no_scale", b"#binvox 1\ndim 2 2 2\ntranslate 0 0 0\ndata\n" + R8, "missing 'scale'"),
    ("scale_zero", HEADER.replace(b"scale 1", b"scale 0") + R8, "'scale' must be positive and finite, got 0"),
    ("scale_neg", HEADER.replace(b"scale 1", b"scale -2") + R8, "got -2"),
    ("scale_nan", HEADER.replace(b"scale 1", b"scale nan") + R8, "non-numeric 'scale' value 'nan'"),
    ("scale_inf", HEADER.replace(b"scale 1", b"scale inf") + R8, "non-numeric 'scale' value 'inf'"),
    ("translate_nan", HEADER.replace(b"translate 0 0 0", b"translate 0 nan 0") + R8, "non-numeric 'translate' value 'nan'"),
    ("version3", HEADER.replace(b"#binvox 1", b"#binvox 3") + R8, "unknown version 3"),
    ("version_text", HEADER.replace(b"#binvox 1", b"#binvox one") + R8, "non-numeric version 'one'"),
    ("bad_magic", HEADER.replace(b"#binvox", b"#voxbin") + R8, "bad magic '#voxbin 1'"),
    ("binary", bytes(range(256)) * 4, "bad magic"),
    ("empty_file", b"", "bad magic"),
    ("dim_text", HEADER.replace(b"dim 2 2 2", b"dim 2 two 2") + R8, "non-numeric 'dim' value 'two'"),
    ("dim_float", HEADER.replace(b"dim 2 2 2", b"dim 2 2 2.0") + R8, "non-numeric 'dim' value '2.0'"),
    ("dim_zero", HEADER.replace(b"dim 2 2 2", b"dim 0 0 0") + R8, "non-positive 'dim' value 0"),
    ("dim_count", HEADER.replace(b"dim 2 2 2", b"dim 2 2") + R8, "'dim' needs 3 value(s), got 2"),
    ("translate_text", HEADER.replace(b"translate 0 0 0", b"translate 0 x 0") + R8,
     "non-numeric 'translate' value 'x'"),
    ("scale_text", HEADER.replace(b"scale 1", b"scale 1m") + R8, "non-numeric 'scale' value '1m'"),
    ("non_cubic", HEADER.replace(b"dim 2 2 2", b"dim 32 32 16") + R8, "non-cubic dims 32 32 16 are not supported"),
    ("no_data_line", b"#binvox 1\ndim 2 2 2\ntranslate 0 0 0\nscale 1\n", "without a 'data' line"),
    ("unknown_key", HEADER.replace(b"scale 1\n", b"scale 1\ncolour red\n") + R8, "unknown header key 'colour'"),
    ("duplicate_key", HEADER.replace(b"scale 1\n", b"scale 1\nscale 2\n") + R8, "duplicate header key 'scale'"),
    ("too_big", HEADER.replace(b"dim 2 2 2", b"dim 100000 100000 100000") + R8, "over the grid memory limit"),
    # only the format's decimal numbers: no Python-only syntax (1_0 would be 10), no hex, no inf/nan
    ("scale_underscore", HEADER.replace(b"scale 1", b"scale 1_0") + R8, "non-numeric 'scale' value '1_0'"),
    ("scale_hex", HEADER.replace(b"scale 1", b"scale 0x10") + R8, "non-numeric 'scale' value '0x10'"),
    ("scale_infinity", HEADER.replace(b"scale 1", b"scale Infinity") + R8, "non-numeric 'scale' value 'Infinity'"),
    ("translate_underscore", HEADER.replace(b"translate 0 0 0", b"translate 0 1_0 0") + R8,
     "non-numeric 'translate' value '1_0'"),
    ("dim_underscore", HEADER.replace(b"dim 2 2 2", b"dim 2_0 2_0 2_0") + R8, "non-numeric 'dim' value '2_0'"),
    ("dim_unicode", HEADER.replace(b"dim 2 2 2", "dim \u0662 2 2".encode()) + R8, "non-numeric 'dim' value"),
    ("version_underscore", HEADER.replace(b"#binvox 1", b"#binvox 0_1") + R8, "non-numeric version '0_1'"),
    # numbers the format allows but the geometry cannot use: refused in one line (was OverflowError)
    ("scale_subnormal", HEADER.replace(b"scale 1", b"scale 1e-320") + R8, "'scale' 1e-320: the voxel size 5e-321 m"),
    ("scale_huge", HEADER.replace(b"scale 1", b"scale 1e400") + R8, "must be positive and finite, got 1e400"),
    ("scale_far", HEADER.replace(b"scale 1", b"scale 1e30") + R8, "at most 1e+09 m"),
    ("translate_huge", HEADER.replace(b"translate 0 0 0", b"translate 0 1e400 0") + R8, "overflows to infinity"),
    ("translate_far", HEADER.replace(b"translate 0 0 0", b"translate 0 1e300 0") + R8, "within 1e+09 m"),
]


@pytest.mark.parametrize("name,content,expected", BAD, ids=[b[0] for b in BAD])
def test_refusals(tmp_path, name, content, expected):
    path = craft(tmp_path, f"bad_{name}", content)
    with pytest.raises(GridError) as info:
        read_binvox(path)
    msg = str(info.value)
    assert str(path) in msg, msg
    assert expected in msg, msg
    assert "\n" not in msg


def test_missing_file(tmp_path):
    with pytest.raises(GridError, match="cannot open"):
        read_binvox(tmp_path / "nope.binvox")


def test_memory_limit_refused_before_allocating(tmp_path):
    path = craft(tmp_path, "huge", HEADER.replace(b"dim 2 2 2", b"dim 100000 100000 100000") + R8)
    tracemalloc.start()
    try:
        with pytest.raises(GridError, match=r"the dense 131072\^3 grid would allocate .* \(2251799813685248 bytes\)"):
            read_binvox(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20, f"peak {peak} bytes: something was allocated"


def test_memory_limit_is_the_padded_dense_size(tmp_path):
    data = bytes((0, 255)) * 128 + bytes((0, 128))  # 32768 free voxels
    path = craft(tmp_path, "d32", HEADER.replace(b"dim 2 2 2", b"dim 32 32 32") + data)
    assert read_binvox(path, memory_limit=32 ** 3)[0].resolution == 32
    with pytest.raises(GridError, match=r"over the grid memory limit of .* \(32767 bytes, VOXCEGAR_GRID_MEMORY_GB\)"):
        read_binvox(path, memory_limit=32 ** 3 - 1)
    # dim 20 pads to 32: the 32^3 grid is what must fit.
    path20 = craft(tmp_path, "d20", HEADER.replace(b"dim 2 2 2", b"dim 20 20 20") + bytes((0, 200)) * 40)
    with pytest.raises(GridError, match=r"the dense 32\^3 grid would allocate .* \(32768 bytes\)"):
        read_binvox(path20, memory_limit=20 ** 3)


def test_decimal_numbers_as_binvox_writes_them(tmp_path):
    """Signs, leading or trailing points and exponents are the format's; they read as written."""
    content = HEADER.replace(b"translate 0 0 0", b"translate -1.5e-3 +2. .5").replace(b"scale 1", b"scale 2E+0") + R8
    grid, _ = read_binvox(craft(tmp_path, "decimals", content))
    assert grid.translate.tolist() == [-0.0015, 2.0, 0.5] and grid.scale == 2.0
