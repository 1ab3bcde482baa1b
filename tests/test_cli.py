"""The command line as a user meets it: exit codes, reports, one-line errors."""

import json
import subprocess
import sys

import pytest

from conftest import EXE, cli, EXAMPLES

PP = EXAMPLES / "pick_and_place"


def one_line_error(p):
    err = p.stderr.strip().splitlines()
    assert "Traceback" not in p.stderr
    assert len([l for l in err if not l.startswith("voxcegar: warning")]) == 1, p.stderr
    return err[-1]


def test_verify_collision_unsafe_with_json(tmp_path):
    out = tmp_path / "report.json"
    p = cli("verify", PP / "collision.toml", "--backend", "explicit", "--base", 4, "--max", 128, "--json", out)
    assert p.returncode == 1, p.stderr
    assert "UNSAFE" in p.stdout and "to_place_large" in p.stdout
    r = json.loads(out.read_text())
    for key in ("verdict", "backend", "base", "max", "proof", "counterexample", "iterations", "refinements",
                "seconds"):
        assert key in r
    assert r["verdict"] == "unsafe" and r["backend"] == "explicit" and (r["base"], r["max"]) == (4, 128)
    c = r["counterexample"]
    assert c["length"] == len(c["steps"]) and c["voxel"]["resolution"] == 128
    assert set(c["steps"][0]) == {"pose", "segment", "position"}
    lo, hi = c["voxel"]["box"]
    assert all(h > l for l, h in zip(lo, hi, strict=True))
    assert r["refinements"] == sum(len(it["refined"]) for it in r["iterations"])
    assert len(r["iterations"]) == r["refinements"] + 1


def test_verify_safe_exit_zero_and_quiet(tmp_path):
    p = cli("verify", PP / "safe.toml", "--quiet", "--json", tmp_path / "r.json")
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "SAFE (proof: complete)"
    assert json.loads((tmp_path / "r.json").read_text())["counterexample"] is None


def test_timeout_is_unknown_with_reason(tmp_path):
    p = cli("verify", PP / "collision.toml", "--max", 128, "--base", 2, "--timeout", "0.000001", "--quiet",
            "--json", tmp_path / "r.json")
    assert p.returncode == 2
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["verdict"] == "unknown" and "timeout" in r["reason"] and r["counterexample"] is None


def test_state_limit_is_unknown():
    p = cli("verify", PP / "collision.toml", "--max", 16, "--base", 16, "-o", "state_limit=10", "--quiet")
    assert p.returncode == 2 and "state limit" in p.stdout


@pytest.mark.parametrize("args,code,needle", [
    (["verify", "nope.toml"], 3, "nope.toml"),
    (["verify", PP / "collision.toml", "--base", 3], 3, "verify.base"),
    (["verify", PP / "collision.toml", "--max", 512], 3, "max = 512"),
    (["verify", PP / "collision.toml", "--base", 256, "--max", 128], 3, "verify.base"),
    (["verify", PP / "collision.toml", "--backend", "nosuch"], 4, "nosuch"),
    (["verify", PP / "collision.toml", "--refine", "nosuch"], 4, "nosuch"),
    (["verify", PP / "collision.toml", "--encoding", "nosuch"], 4, "nosuch"),
    (["verify", PP / "collision.toml", "-o", "bogus=1"], 4, "bogus"),
    (["verify", PP / "collision.toml", "--bogus-flag"], 3, "bogus-flag"),
    (["info", "missing.binvox"], 3, "missing.binvox"),
    (["verify", PP / "collision.toml", "--json", "/nonexistent/dir/r.json"], 3, "--json"),
    (["verify", PP / "collision.toml", "--figure", "/nonexistent/dir/f.png"], 3, "--figure"),
    (["info", PP / "cell.binvox", "--json", "/nonexistent/dir/i.json"], 3, "--json"),
    (["verify", PP / "collision.toml", "--solver", "z3"], 4, "no option 'solver'"),
])
def test_bad_input_one_line_error_and_code(args, code, needle):
    p = cli(*args)
    assert p.returncode == code, (p.returncode, p.stderr)
    assert needle in p.stderr.strip().splitlines()[-1]
    assert "Traceback" not in p.stderr and "UNSAFE" not in p.stdout and "SAFE" not in p.stdout


def test_bad_scenario_value_names_file_key_value(tmp_path):
    s = (PP / "collision.toml").read_text().replace("radius = 0.04", "radius = -1.0")
    f = tmp_path / "bad.toml"
    f.write_text(s.replace('binvox = "cell.binvox"', f'binvox = "{PP / "cell.binvox"}"'))
    p = cli("verify", f)
    assert p.returncode == 3
    line = one_line_error(p)
    assert "bad.toml" in line and "robot.radius" in line and "-1.0" in line


def test_corrupt_binvox_is_an_input_error(tmp_path):
    (tmp_path / "bad.binvox").write_bytes(b"#binvox 1\ndim 4 4 4\ntranslate 0 0 0\nscale 1\ndata\n\x00")
    p = cli("info", tmp_path / "bad.binvox")
    assert p.returncode == 3 and "bad.binvox" in one_line_error(p)


def test_info_reports_the_frame(shared_data, tmp_path):
    p = cli("info", shared_data / "binvox" / "chair.binvox", "--json", tmp_path / "i.json")
    assert p.returncode == 0, p.stderr
    facts = json.loads((tmp_path / "i.json").read_text())
    assert facts["resolution"] == 32 and facts["solid"] == 1002 and facts["translate"] == [0.0, 0.0, 0.0]
    assert facts["scale"] == pytest.approx(41.133) and facts["voxel_size"] == pytest.approx(41.133 / 32)


def test_plugins_lists_backends_with_availability():
    p = cli("plugins")
    assert p.returncode == 0
    for name in ("explicit", "nusmv", "nuxmv", "bmc", "single", "boxes", "table", "flat"):
        assert name in p.stdout


def test_far_too_many_poses_is_an_input_error(tmp_path):
    f = tmp_path / "tiny_step.toml"
    f.write_text((PP / "collision.toml").read_text().replace("step = 0.01", "step = 1e-9").replace(
        'binvox = "cell.binvox"', f'binvox = "{PP / "cell.binvox"}"'))
    p = cli("verify", f, "--max", 16)
    assert p.returncode == 3 and "motion.step" in one_line_error(p) and "increase the step" in p.stderr


def test_strict_turns_warnings_into_errors(tmp_path):
    f = tmp_path / "outside.toml"
    f.write_text((PP / "safe.toml").read_text().replace("[1.40, 0.60, 1.40], [1.20, 0.40, 1.40]",
                                                        "[1.40, 0.60, 1.40], [1.20, 0.40, 1.59]").replace(
        'binvox = "cell.binvox"', f'binvox = "{PP / "cell.binvox"}"'))
    assert cli("verify", f, "--max", 16, "--quiet").returncode == 0
    p = cli("verify", f, "--max", 16, "--quiet", "--strict")
    assert p.returncode == 3 and "--strict" in p.stderr and "outside the grid" in p.stderr


def test_unknown_backend_in_the_file_names_file_and_key(tmp_path):
    f = tmp_path / "typo.toml"
    f.write_text((PP / "collision.toml").read_text().replace('backend = "explicit"', 'backend = "nusvm"').replace(
        'binvox = "cell.binvox"', f'binvox = "{PP / "cell.binvox"}"'))
    p = cli("verify", f)
    assert p.returncode == 4 and "typo.toml: verify.backend = 'nusvm'" in one_line_error(p)


def test_warnings_are_printed_once(tmp_path):
    f = tmp_path / "outside.toml"
    f.write_text((PP / "safe.toml").read_text().replace("[1.20, 0.40, 1.40]]", "[1.20, 0.40, 1.59]]").replace(
        'binvox = "cell.binvox"', f'binvox = "{PP / "cell.binvox"}"'))
    p = cli("verify", f, "--max", 16)
    assert (p.stdout + p.stderr).count("poses reach outside") == 1, (p.stdout, p.stderr)


def test_grid_memory_limit_is_configurable():
    import os
    env = dict(os.environ, VOXCEGAR_GRID_MEMORY_GB="0.001")  # 1 MiB < 256^3 bytes
    cmd = [str(EXE)] if EXE.exists() else [sys.executable, "-m", "voxcegar.core.cli"]
    p = subprocess.run(cmd + ["info", str(PP / "cell.binvox")], capture_output=True, text=True, env=env,
                       timeout=120, stdin=subprocess.DEVNULL)
    assert p.returncode == 3 and "memory limit" in p.stderr
    env["VOXCEGAR_GRID_MEMORY_GB"] = "lots"
    p = subprocess.run(cmd + ["info", str(PP / "cell.binvox")], capture_output=True, text=True, env=env,
                       timeout=120, stdin=subprocess.DEVNULL)
    assert p.returncode == 3 and "VOXCEGAR_GRID_MEMORY_GB" in p.stderr
