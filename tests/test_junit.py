"""CI outputs: --junit (one test case per scenario), several scenarios and globs, --format json."""

import json
import xml.etree.ElementTree as ET

from conftest import cli, EXAMPLES

PP = EXAMPLES / "pick_and_place"


def test_junit_one_case_per_scenario_worst_exit_code(tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text("name = 1\n")
    out = tmp_path / "j.xml"
    p = cli("verify", PP / "safe.toml", PP / "collision.toml", bad, "--max", 32, "--quiet", "--junit", out)
    assert p.returncode == 3, p.stderr  # bad input outranks UNSAFE and SAFE
    assert f"wrote {out}" in p.stderr and "broken.toml" in p.stderr and "Traceback" not in p.stderr
    root = ET.parse(out).getroot()
    suite = root.find("testsuite")
    cases = suite.findall("testcase")
    assert [c.get("file") for c in cases] == [str(PP / "safe.toml"), str(PP / "collision.toml"), str(bad)]
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("3", "1", "1")
    assert cases[0].find("failure") is None and cases[0].find("error") is None
    f = cases[1].find("failure")
    assert f.get("type") == "UNSAFE" and f.get("message").startswith("UNSAFE: ") and "segment" in f.get("message")
    assert cases[2].find("error").get("type") == "exit 3"


def test_unknown_is_an_error_and_exit_2(tmp_path):
    out = tmp_path / "j.xml"
    p = cli("verify", PP / "collision.toml", "--max", 16, "--base", 16, "-o", "state_limit=10", "--quiet",
            "--junit", out)
    assert p.returncode == 2
    case = ET.parse(out).getroot().find("testsuite/testcase")
    assert case.find("error").get("type") == "UNKNOWN" and "state limit" in case.find("error").get("message")


def test_glob_and_stem_outputs(tmp_path):
    p = cli("verify", str(PP / "safe*.toml"), str(PP / "near_miss.toml"), "--max", 32, "--quiet",
            "--json", tmp_path / "{stem}.json")
    assert p.returncode == 1, p.stderr  # UNSAFE outranks SAFE
    assert json.loads((tmp_path / "safe.json").read_text())["verdict"] == "safe"
    assert json.loads((tmp_path / "near_miss.json").read_text())["verdict"] == "unsafe"
    assert "2 scenarios: 1 SAFE, 1 UNSAFE" in p.stdout


def test_several_scenarios_need_stem_and_matching_glob(tmp_path):
    p = cli("verify", PP / "safe.toml", PP / "collision.toml", "--json", tmp_path / "r.json")
    assert p.returncode == 3 and "{stem}" in p.stderr and not (tmp_path / "r.json").exists()
    p = cli("verify", str(tmp_path / "*.toml"))
    assert p.returncode == 3 and "no scenario file matches" in p.stderr


def test_format_json_on_stdout():
    p = cli("verify", PP / "safe.toml", "--max", 32, "--format", "json")
    assert p.returncode == 0
    r = json.loads(p.stdout)
    assert r["verdict"] == "safe" and "SAFE" in p.stderr
    p = cli("verify", PP / "safe.toml", PP / "near_miss.toml", "--max", 32, "--format", "json", "-q")
    assert [r["verdict"] for r in json.loads(p.stdout)] == ["safe", "unsafe"] and p.returncode == 1


def test_hostile_names_are_escaped_in_xml(tmp_path):
    from voxcegar.core.junit import CaseResult, write_junit
    name = "</testcase><x a='\"'>&\x01\x1b[31m"
    report = {"verdict": "unknown", "name": name, "reason": name, "notes": [name], "warnings": [name],
              "iterations": [], "backend": "explicit", "base": 4, "max": 8, "motion_refinements": 0}
    path = write_junit([CaseResult(name, 2, report, None, 0.1), CaseResult(name, 3, None, name, 0.0)],
                       tmp_path / "j.xml")
    cases = ET.parse(path).getroot().findall("testsuite/testcase")
    assert len(cases) == 2
    assert cases[0].find("error").get("message").startswith("UNKNOWN: </testcase><x a='\"'>&")
