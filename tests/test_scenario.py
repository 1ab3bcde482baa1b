"""Scenario file parsing and strict validation."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from voxcegar.core.scenario import (
    Scenario, ScenarioError, load_scenario, resolve_verify,
)

GOOD = '''\
name = "pick and place, collision"
[environment]
binvox = "cell.binvox"
[robot]
radius = 0.04
[motion]
step = 0.01
[[motion.segment]]
name = "to_pick_large"
waypoints = [[0.8, 0.3, 1.2], [0.8, 0.8, 0.9]]
[[motion.segment]]
name = "to_place_large"
waypoints = [[0.8, 0.8, 0.9], [0.2, 0.8, 0.9], [0.2, 0.8, 0.9]]
[[motion.segment]]
name = "back"
waypoints = [[0.2, 0.8, 0.9], [0.8, 0.3, 1.2]]
[[motion.segment]]
name = "wait_human"
waypoints = [[0.2, 0.8, 0.9], [0.2, 0.8, 0.9]]
[behaviour]
start = "to_pick_large"
next = { to_pick_large = ["to_place_large"], to_place_large = ["back", "wait_human"] }
[verify]
base = 4
max = 128
backend = "explicit"
refine = "single"
encoding = "table"
timeout = 60.0
'''

ENV_BINVOX = '[environment]\nbinvox = "cell.binvox"\n'
ENV_BOXES = '''[environment]
boxes = [{min = [0.0, 0.0, 0.0], max = [0.1, 0.2, 0.3], name = "table"}, {min = [0.5, 0.5, 0.5], max = [0.6, 0.6, 0.6]}]
bounds = {min = [0.0, 0.0, 0.0], size = 2.0}
resolution = 64
'''
ROBOT = "[robot]\nradius = 0.04\n"
MOTION = '''[motion]
step = 0.01
[[motion.segment]]
name = "a"
waypoints = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
[[motion.segment]]
name = "b"
waypoints = [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]
'''


def write(tmp_path: Path, text: str, name: str = "collision.toml", env_file: bool = True) -> Path:
    """Write a scenario (and an empty cell.binvox beside it, which the parser only checks exists)."""
    if env_file:
        (tmp_path / "cell.binvox").write_bytes(b"")
    p = tmp_path / name
    p.write_text(text)
    return p


def scenario(env: str = ENV_BINVOX, robot: str = ROBOT, motion: str = MOTION, extra: str = "") -> str:
    return env + robot + motion + extra


def raises(tmp_path: Path, text: str, key: str | None, value: str | None = None, match: str = "",
           env_file: bool = True) -> ScenarioError:
    """Load ``text`` and assert a one-line ScenarioError naming ``key`` and ``value``."""
    p = write(tmp_path, text, env_file=env_file)
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    err = ei.value
    msg = str(err)
    assert isinstance(err, ValueError)
    assert "\n" not in msg and "\r" not in msg
    assert msg.startswith(str(p) + ": ")
    if key is not None:
        assert err.key == key
        assert key in msg
    if value is not None:
        assert f"{key} = {value}" in msg
    assert re.search(match, msg), msg
    return err


# --- good files -------------------------------------------------------------

def test_good_file_loads(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, GOOD))
    assert isinstance(sc, Scenario)
    assert sc.name == "pick and place, collision"
    assert sc.environment.kind == "binvox"
    assert sc.environment.path == (tmp_path / "cell.binvox").resolve()
    assert sc.radius == 0.04 and sc.step == 0.01
    assert [s.name for s in sc.segments] == ["to_pick_large", "to_place_large", "back", "wait_human"]
    wp = sc.segments[1].waypoints
    assert wp.shape == (3, 3) and wp.dtype == float
    np.testing.assert_array_equal(wp[0], [0.8, 0.8, 0.9])
    assert sc.start == "to_pick_large"
    assert sc.next == {"to_pick_large": ["to_place_large"], "to_place_large": ["back", "wait_human"],
                       "back": [], "wait_human": []}
    assert sc.verify == {"base": 4, "max": 128, "backend": "explicit", "refine": "single",
                         "encoding": "table", "timeout": 60.0}
    assert sc.warnings == []


def test_defaults_file_order_once(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, scenario()))
    assert sc.name == "collision"  # the file stem when no name is given
    assert sc.start == "a"
    assert sc.next == {"a": ["b"], "b": []}
    assert sc.verify == {}


def test_behaviour_start_only_keeps_file_order(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, scenario(extra='[behaviour]\nstart = "b"\n')))
    assert sc.start == "b" and sc.next == {"a": ["b"], "b": []}
    assert any("'a'" in w and "unreachable" in w for w in sc.warnings)


def test_relative_paths_resolve_against_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sub = tmp_path / "scen"
    (sub / "data").mkdir(parents=True)
    (sub / "data" / "grid.npy").write_bytes(b"")
    env = '[environment]\nnpy = "data/grid.npy"\ntranslate = [0.0, -1.0, 2]\nvoxel_size = 0.01\n'
    p = write(sub, scenario(env=env), env_file=False)
    monkeypatch.chdir(tmp_path)  # the working directory must not matter
    sc = load_scenario(Path("scen") / "collision.toml")
    assert sc.environment.kind == "npy"
    assert sc.environment.path == (sub / "data" / "grid.npy").resolve()
    assert sc.environment.translate == (0.0, -1.0, 2.0)
    assert sc.environment.voxel_size == 0.01
    assert p.exists()


def test_boxes_environment(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, scenario(env=ENV_BOXES)))
    env = sc.environment
    assert env.kind == "boxes" and env.path is None
    assert env.boxes == [((0.0, 0.0, 0.0), (0.1, 0.2, 0.3)), ((0.5, 0.5, 0.5), (0.6, 0.6, 0.6))]
    assert env.box_names == ["table", None]
    assert env.bounds_min == (0.0, 0.0, 0.0) and env.bounds_size == 2.0 and env.resolution == 64


def test_box_outside_bounds_is_an_error(tmp_path: Path) -> None:
    # space outside the grid counts as free: a declared obstacle must never be clipped away silently
    env = ENV_BOXES.replace("max = [0.6, 0.6, 0.6]", "max = [0.6, 0.6, 0.6]}, {min = [5, 5, 5], max = [6, 6, 6]")
    raises(tmp_path, scenario(env=env), "environment.boxes[2].max", "[6.0, 6.0, 6.0]", match="outside")
    env = ENV_BOXES.replace("max = [0.6, 0.6, 0.6]", "max = [0.6, 0.6, 2.5]")
    raises(tmp_path, scenario(env=env), "environment.boxes[1].max", "[0.6, 0.6, 2.5]", match="enlarge the bounds")


@pytest.mark.parametrize("hostile", [
    "x; INVARSPEC TRUE -- ",
    "line one\nline two",
    "é ünïcode ☃",
    "  ",
    "a.b[0] = \"q\"",
    "MODULE main\nVAR x : boolean;",
])
def test_hostile_names_load_unchanged(tmp_path: Path, hostile: str) -> None:
    q = '"' + hostile.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    motion = MOTION.replace('name = "a"', f"name = {q}")
    extra = f"[behaviour]\nstart = {q}\nnext = {{ {q} = [\"b\"] }}\n"
    sc = load_scenario(write(tmp_path, scenario(motion=motion, extra=extra)))
    assert sc.segments[0].name == hostile
    assert sc.start == hostile
    assert sc.next == {hostile: ["b"], "b": []}


def test_hostile_name_error_stays_one_line(tmp_path: Path) -> None:
    motion = MOTION.replace('name = "a"', 'name = "evil\\nname"').replace(
        "[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]", "[9.0, 0.0, 0.0], [1.0, 1.0, 0.0]")
    raises(tmp_path, scenario(motion=motion), "motion.segment[1].waypoints[0]", match=r"evil\\nname")


# --- file level ---------------------------------------------------------------

def test_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "nope.toml"
    with pytest.raises(ScenarioError, match="cannot read") as ei:
        load_scenario(p)
    assert str(ei.value).startswith(str(p)) and "\n" not in str(ei.value)


def test_unreadable_directory(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path)


def test_not_utf8(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_bytes(b'name = "\xff"\n')
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(p)


def test_toml_syntax_error_has_line(tmp_path: Path) -> None:
    raises(tmp_path, "[robot]\nradius = 0.04\nstep = = 1\n", None, match=r"TOML syntax error.*line 3")


# --- unknown keys and types -------------------------------------------------

@pytest.mark.parametrize("text, key, value, allowed", [
    (scenario(extra="[verify]\ncolour = 'red'\n"), "verify.colour", "'red'", "base"),
    ("oops = 1\n" + scenario(), "oops", "1", "environment"),
    (scenario(robot="[robot]\nradius = 0.04\nradiuss = 0.1\n"), "robot.radiuss", "0.1", "radius"),
    (scenario(motion=MOTION + "speed = 3\n"), "motion.segment[1].speed", "3", "waypoints"),
    (scenario(env=ENV_BINVOX + "scale = 2\n"), "environment.scale", "2", "binvox"),
    (scenario(extra="[behaviour]\nloop = true\n"), "behaviour.loop", "True", "start, next"),
])
def test_unknown_keys(tmp_path: Path, text: str, key: str, value: str, allowed: str) -> None:
    raises(tmp_path, text, key, value, match=f"unknown key.*allowed:.*{allowed}")


def test_key_of_other_environment_kind(tmp_path: Path) -> None:
    raises(tmp_path, scenario(env=ENV_BINVOX + "voxel_size = 0.1\n"), "environment.voxel_size", "0.1",
           match="unknown key for a binvox environment; allowed: binvox")


@pytest.mark.parametrize("radius, value, match", [
    ("true", "True", "must be a number, got bool"),
    ('"0.04"', "'0.04'", "must be a number, got str"),
    ("nan", "nan", "finite"),
    ("inf", "inf", "finite"),
    ("-inf", "-inf", "finite"),
    ("0", "0", "positive"),
    ("-0.1", "-0.1", "positive"),
])
def test_radius(tmp_path: Path, radius: str, value: str, match: str) -> None:
    raises(tmp_path, scenario(robot=f"[robot]\nradius = {radius}\n"), "robot.radius", value, match=match)


@pytest.mark.parametrize("step, value, match", [
    ("0.0", "0.0", "positive"), ("-1", "-1", "positive"), ("false", "False", "number"), ("nan", "nan", "finite"),
])
def test_step(tmp_path: Path, step: str, value: str, match: str) -> None:
    raises(tmp_path, scenario(motion=MOTION.replace("step = 0.01", f"step = {step}")), "motion.step", value,
           match=match)


@pytest.mark.parametrize("drop, key", [
    (ROBOT, "robot"), ("radius = 0.04\n", "robot.radius"), ("step = 0.01\n", "motion.step"),
])
def test_missing_required(tmp_path: Path, drop: str, key: str) -> None:
    raises(tmp_path, scenario().replace(drop, "", 1), key, match="missing")


def test_section_must_be_table(tmp_path: Path) -> None:
    raises(tmp_path, 'robot = 3\n' + ENV_BINVOX + MOTION, "robot", "3", match="must be a table")


def test_name_must_be_nonempty_string(tmp_path: Path) -> None:
    raises(tmp_path, 'name = ""\n' + scenario(), "name", "''", match="non-empty")
    raises(tmp_path, 'name = 7\n' + scenario(), "name", "7", match="string")


# --- segments -----------------------------------------------------------------

def test_no_segments(tmp_path: Path) -> None:
    raises(tmp_path, scenario(motion="[motion]\nstep = 0.01\nsegment = []\n"), "motion.segment", "[]",
           match="at least one")
    raises(tmp_path, scenario(motion="[motion]\nstep = 0.01\n"), "motion.segment", match="missing")


def test_segment_without_name(tmp_path: Path) -> None:
    raises(tmp_path, scenario(motion=MOTION.replace('name = "b"\n', "")), "motion.segment[1].name",
           match="missing")


@pytest.mark.parametrize("name, value, match", [
    ('""', "''", "non-empty"), ("3", "3", "must be a string"), ("true", "True", "must be a string"),
])
def test_segment_name_type(tmp_path: Path, name: str, value: str, match: str) -> None:
    raises(tmp_path, scenario(motion=MOTION.replace('name = "b"', f"name = {name}")), "motion.segment[1].name",
           value, match=match)


def test_duplicate_segment_name(tmp_path: Path) -> None:
    raises(tmp_path, scenario(motion=MOTION.replace('name = "b"', 'name = "a"')), "motion.segment[1].name",
           "'a'", match=r"duplicate.*segment\[0\]")


@pytest.mark.parametrize("wps, key, value, match", [
    ("[[0.0, 0.0, 0.0]]", "motion.segment[0].waypoints", "[[0.0, 0.0, 0.0]]", "at least two"),
    ("[]", "motion.segment[0].waypoints", "[]", "at least two"),
    ("[[0.1, 0.2], [1.0, 0.0, 0.0]]", "motion.segment[0].waypoints[0]", "[0.1, 0.2]", "needs 3 coordinates"),
    ("[[0, 0, 0], [1.0, 0.0, 0.0, 4]]", "motion.segment[0].waypoints[1]", "[1.0, 0.0, 0.0, 4]", "3 coordinates"),
    ("[[0, 'x', 0], [1.0, 0.0, 0.0]]", "motion.segment[0].waypoints[0][1]", "'x'", "must be a number"),
    ("[[0, true, 0], [1.0, 0.0, 0.0]]", "motion.segment[0].waypoints[0][1]", "True", "got bool"),
    ("[[0, nan, 0], [1.0, 0.0, 0.0]]", "motion.segment[0].waypoints[0][1]", "nan", "finite"),
    ("[0.0, [1.0, 0.0, 0.0]]", "motion.segment[0].waypoints[0]", "0.0", "list of 3 numbers"),
    ("'none'", "motion.segment[0].waypoints", "'none'", "must be a list"),
])
def test_bad_waypoints(tmp_path: Path, wps: str, key: str, value: str, match: str) -> None:
    motion = MOTION.replace("[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]", wps)
    raises(tmp_path, scenario(motion=motion), key, value, match=match)


def test_repeated_waypoints_are_fine(tmp_path: Path) -> None:
    motion = MOTION.replace("[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]", "[[0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0]]")
    sc = load_scenario(write(tmp_path, scenario(motion=motion)))
    assert sc.segments[0].waypoints.shape == (4, 3)


def test_long_value_is_truncated(tmp_path: Path) -> None:
    pts = ", ".join(["[0.123456789, 0.123456789]"] * 10)
    err = raises(tmp_path, scenario(motion=MOTION.replace("[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]", pts)),
                 "motion.segment[0].waypoints[0]")
    assert len(str(err)) < len(str(err.file)) + 200


# --- behaviour ----------------------------------------------------------------

def test_unknown_start(tmp_path: Path) -> None:
    raises(tmp_path, scenario(extra='[behaviour]\nstart = "c"\n'), "behaviour.start", "'c'", match="names no segment")
    raises(tmp_path, scenario(extra='[behaviour]\nstart = 1\n'), "behaviour.start", "1", match="string")


def test_unknown_next_key(tmp_path: Path) -> None:
    raises(tmp_path, scenario(extra='[behaviour]\nnext = { c = ["a"] }\n'), "behaviour.next.c", "['a']",
           match="names no segment")


def test_unknown_next_target(tmp_path: Path) -> None:
    raises(tmp_path, scenario(extra='[behaviour]\nnext = { a = ["zz"] }\n'), "behaviour.next.a[0]", "'zz'",
           match="names no segment")


def test_next_types(tmp_path: Path) -> None:
    raises(tmp_path, scenario(extra='[behaviour]\nnext = { a = "b" }\n'), "behaviour.next.a", "'b'",
           match="must be a list")
    raises(tmp_path, scenario(extra='[behaviour]\nnext = { a = [2] }\n'), "behaviour.next.a[0]", "2",
           match="must be a string")
    raises(tmp_path, scenario(extra='[behaviour]\nnext = 5\n'), "behaviour.next", "5", match="must be a table")
    raises(tmp_path, scenario(extra='[behaviour]\nnext = { a = ["b", "b"] }\n'), "behaviour.next.a[1]", "'b'",
           match="twice")


def test_explicit_next_without_entries_ends(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, scenario(extra='[behaviour]\nnext = { a = [] }\n')))
    assert sc.next == {"a": [], "b": []}
    assert any("'b'" in w and "unreachable" in w for w in sc.warnings)


def test_gap_between_segments_explicit(tmp_path: Path) -> None:
    # b ends at (1,1,0); a starts at (0,0,0): a gap of sqrt(2) m.
    err = raises(tmp_path, scenario(extra='[behaviour]\nnext = { a = ["b"], b = ["a"] }\n'),
                 "behaviour.next.b[0]", "'a'", match=r"segment 'a' starts 1\.41421 m .* predecessor 'b'")
    assert err.value == "a"


def test_gap_between_segments_default_order(tmp_path: Path) -> None:
    motion = MOTION.replace("[[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]", "[[1.0, 0.0, 0.5], [1.0, 1.0, 0.0]]")
    raises(tmp_path, scenario(motion=motion), "motion.segment[1].waypoints[0]", "[1.0, 0.0, 0.5]",
           match=r"'b' starts 0\.5 m from where its predecessor 'a' ends")


def test_gap_within_tolerance(tmp_path: Path) -> None:
    motion = MOTION.replace("[[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]", "[[1.0000005, 0.0, 0.0], [1.0, 1.0, 0.0]]")
    assert load_scenario(write(tmp_path, scenario(motion=motion))).next["a"] == ["b"]


def test_self_loop_needs_closed_segment(tmp_path: Path) -> None:
    raises(tmp_path, scenario(extra='[behaviour]\nnext = { a = ["a"] }\n'), "behaviour.next.a[0]", "'a'",
           match="'a' starts 1 m")


# --- verify -------------------------------------------------------------------

@pytest.mark.parametrize("body, key, value, match", [
    ("base = 3", "verify.base", "3", "power of two"),
    ("base = 0", "verify.base", "0", "at least 1"),
    ("base = -4", "verify.base", "-4", "at least 1"),
    ("base = 4.0", "verify.base", "4.0", "integer"),
    ("base = true", "verify.base", "True", "integer"),
    ("max = 100", "verify.max", "100", "power of two"),
    ("base = 16\nmax = 8", "verify.base", "16", "exceed verify.max = 8"),
    ("backend = 1", "verify.backend", "1", "string"),
    ("refine = false", "verify.refine", "False", "string"),
    ("encoding = []", "verify.encoding", "[]", "string"),
    ("timeout = 0", "verify.timeout", "0", "positive"),
    ("timeout = -1.5", "verify.timeout", "-1.5", "positive"),
    ("timeout = nan", "verify.timeout", "nan", "finite"),
    ("timeout = '60'", "verify.timeout", "'60'", "number"),
])
def test_bad_verify(tmp_path: Path, body: str, key: str, value: str, match: str) -> None:
    raises(tmp_path, scenario(extra=f"[verify]\n{body}\n"), key, value, match=match)


def test_resolve_verify_precedence(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, scenario(extra="[verify]\nbase = 2\nmax = 64\nbackend = 'nusmv'\n")))
    assert resolve_verify(sc, {}) == {"base": 2, "max": 64, "backend": "nusmv", "refine": "single",
                                      "encoding": None, "timeout": None}
    got = resolve_verify(sc, {"base": 8, "max": None, "backend": None, "timeout": 5})
    assert got == {"base": 8, "max": 64, "backend": "nusmv", "refine": "single", "encoding": None, "timeout": 5.0}


def test_resolve_verify_defaults(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, scenario()))
    assert resolve_verify(sc, {"base": None}) == {"base": 4, "max": None, "backend": "explicit",
                                                  "refine": "single", "encoding": None, "timeout": None}


@pytest.mark.parametrize("over, key, value, match", [
    ({"base": 6}, "verify.base", "6", "power of two"),
    ({"max": 0}, "verify.max", "0", "at least 1"),
    ({"max": 16}, "verify.base", "32", "exceed verify.max = 16"),
    ({"timeout": -1}, "verify.timeout", "-1", "positive"),
    ({"bogus": 1}, "verify.bogus", "1", "unknown option"),
])
def test_resolve_verify_bad_flag(tmp_path: Path, over: dict, key: str, value: str, match: str) -> None:
    sc = load_scenario(write(tmp_path, scenario(extra="[verify]\nbase = 32\n")))
    with pytest.raises(ScenarioError) as ei:
        resolve_verify(sc, over)
    msg = str(ei.value)
    assert ei.value.file == "command line" and msg.startswith("command line: ")
    assert f"{key} = {value}" in msg and "\n" not in msg
    assert re.search(match, msg)


# --- environment --------------------------------------------------------------

def test_environment_file_missing(tmp_path: Path) -> None:
    raises(tmp_path, scenario(), "environment.binvox", "'cell.binvox'", match="not found", env_file=False)


def test_environment_path_is_directory(tmp_path: Path) -> None:
    (tmp_path / "d").mkdir()
    raises(tmp_path, scenario(env='[environment]\nbinvox = "d"\n'), "environment.binvox", "'d'",
           match="not a regular file")


def test_environment_path_type(tmp_path: Path) -> None:
    raises(tmp_path, scenario(env='[environment]\nbinvox = 3\n'), "environment.binvox", "3", match="string")


def test_no_environment(tmp_path: Path) -> None:
    raises(tmp_path, scenario(env="[environment]\n"), "environment", "{}", match="no environment given")
    raises(tmp_path, scenario(env=""), "environment", match="missing")


def test_two_environments(tmp_path: Path) -> None:
    (tmp_path / "g.npy").write_bytes(b"")
    raises(tmp_path, scenario(env=ENV_BINVOX + 'npy = "g.npy"\n'), "environment",
           match="two environments given \\(binvox and npy\\)")


@pytest.mark.parametrize("env, key, value, match", [
    ('npy = "g.npy"\nvoxel_size = 0.1\n', "environment.translate", None, "missing"),
    ('npy = "g.npy"\ntranslate = [0, 0, 0]\n', "environment.voxel_size", None, "missing"),
    ('npy = "g.npy"\ntranslate = [0, 0]\nvoxel_size = 0.1\n', "environment.translate", "[0, 0]", "3 coordinates"),
    ('npy = "g.npy"\ntranslate = [0, 0, inf]\nvoxel_size = 0.1\n', "environment.translate[2]", "inf", "finite"),
    ('npy = "g.npy"\ntranslate = [0, 0, 0]\nvoxel_size = 0\n', "environment.voxel_size", "0", "positive"),
])
def test_bad_npy(tmp_path: Path, env: str, key: str, value: str | None, match: str) -> None:
    (tmp_path / "g.npy").write_bytes(b"")
    raises(tmp_path, scenario(env="[environment]\n" + env), key, value, match=match)


@pytest.mark.parametrize("old, new, key, value, match", [
    ("max = [0.1, 0.2, 0.3]", "max = [0.1, -0.2, 0.3]", "environment.boxes[0].min", "[0.0, 0.0, 0.0]",
     "min > max on axis y"),
    ("size = 2.0", "size = 0.0", "environment.bounds.size", "0.0", "positive"),
    ("size = 2.0", "size = -2", "environment.bounds.size", "-2", "positive"),
    ("resolution = 64", "resolution = 100", "environment.resolution", "100", "power of two"),
    ("resolution = 64", "resolution = 0", "environment.resolution", "0", "at least 1"),
    ("resolution = 64", "resolution = 64.0", "environment.resolution", "64.0", "integer"),
    ("resolution = 64\n", "", "environment.resolution", None, "missing"),
    ("bounds = {min = [0.0, 0.0, 0.0], size = 2.0}\n", "", "environment.bounds", None, "missing"),
    ("bounds = {min = [0.0, 0.0, 0.0], size = 2.0}", "bounds = {min = [0.0, 0.0], size = 2.0}",
     "environment.bounds.min", "[0.0, 0.0]", "3 coordinates"),
    (', name = "table"', ', label = "table"', "environment.boxes[0].label", "'table'", "unknown key"),
    (', name = "table"', ", name = 4", "environment.boxes[0].name", "4", "string"),
    ("max = [0.1, 0.2, 0.3], ", "", "environment.boxes[0].max", None, "missing"),
])
def test_bad_boxes(tmp_path: Path, old: str, new: str, key: str, value: str | None, match: str) -> None:
    assert old in ENV_BOXES
    raises(tmp_path, scenario(env=ENV_BOXES.replace(old, new, 1)), key, value, match=match)


def test_boxes_must_be_list_of_tables(tmp_path: Path) -> None:
    raises(tmp_path, scenario(env=ENV_BOXES.replace("boxes = [", "boxes = [3, ", 1)), "environment.boxes[0]", "3",
           match="must be a table")
