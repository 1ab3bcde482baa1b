"""Backend options: one converter, driven by each option's declared type (issue 8)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from conftest import cli, EXAMPLES, require_backend
from voxcegar.backends.bmc import BmcBackend
from voxcegar.backends.explicit import ExplicitBackend
from voxcegar.backends.smv import NuSMVBackend, NuXmvBackend
from voxcegar.core.backend import Backend
from voxcegar.core.plugins import PluginError

PP = EXAMPLES / "pick_and_place"


class _Typed(Backend):
    """A backend with one option of every declared kind (never checks anything)."""

    name = "typed"
    options = {"flag": (bool, False, ""), "count": (int, 3, ""), "ratio": (float, 0.5, ""),
               "mode": (("fast", "slow"), "fast", ""), "label": (str, "x", "")}

    def check(self, model, *, timeout=None, progress=None):  # pragma: no cover - never called
        raise NotImplementedError


@pytest.mark.parametrize("text,value", [
    ("true", True), ("TRUE", True), ("Yes", True), ("on", True), ("1", True), (" on ", True),
    ("false", False), ("False", False), ("no", False), ("NO", False), ("off", False), ("0", False),
])
def test_bool_words(text, value):
    assert _Typed.parse_options({"flag": text}) == {"flag": value}
    assert NuSMVBackend(reorder=text).opts["reorder"] is value


@pytest.mark.parametrize("text", ["maybe", "", "2", "-1", "tru", "none", "1.0"])
def test_bool_refuses_other_words(text):
    with pytest.raises(PluginError) as exc:
        NuSMVBackend.parse_options({"reorder": text})
    msg = str(exc.value)
    assert "reorder" in msg and repr(text) in msg and "boolean" in msg and "\n" not in msg


@pytest.mark.parametrize("text,value", [("100000", 100000), ("-3", -3), ("+7", 7), (" 12 ", 12), ("0", 0)])
def test_int_text(text, value):
    assert ExplicitBackend(state_limit=text).opts["state_limit"] == value


@pytest.mark.parametrize("text", ["1.9", "1e3", "", "ten", "0x10", "1_000", "2.0", "nan", "true"])
def test_int_refuses_non_integer_text(text):
    with pytest.raises(PluginError, match=r"state_limit = .*expected an integer"):
        ExplicitBackend.parse_options({"state_limit": text})


@pytest.mark.parametrize("value", [1.9, 2.0, True, None, [1]])
def test_int_refuses_values_of_other_types(value):
    with pytest.raises(PluginError, match="state_limit"):
        ExplicitBackend(state_limit=value)


def test_typed_values_pass_through():
    b = _Typed(flag=True, count=5, ratio=2, mode="slow", label="y")
    assert b.opts == {"flag": True, "count": 5, "ratio": 2.0, "mode": "slow", "label": "y"}
    assert _Typed().opts == {"flag": False, "count": 3, "ratio": 0.5, "mode": "fast", "label": "x"}


@pytest.mark.parametrize("text,value", [("1.5", 1.5), ("2", 2.0), ("-0.25", -0.25), ("1e-3", 0.001)])
def test_float_text(text, value):
    assert _Typed.parse_options({"ratio": text}) == {"ratio": value}


@pytest.mark.parametrize("text", ["nan", "inf", "-inf", "1e999", "", "half"])
def test_float_refuses_non_finite_and_non_numbers(text):
    with pytest.raises(PluginError, match="ratio = .*finite number"):
        _Typed.parse_options({"ratio": text})


def test_choices():
    assert _Typed.parse_options({"mode": "slow"}) == {"mode": "slow"}
    with pytest.raises(PluginError, match=r"mode = 'Slow'.*one of fast, slow"):
        _Typed.parse_options({"mode": "Slow"})
    assert NuXmvBackend.parse_options({"engine": "bdd"}) == {"engine": "bdd"}
    with pytest.raises(PluginError, match="engine = 'sat'.*one of ic3, bdd, bmc"):
        NuXmvBackend.parse_options({"engine": "sat"})
    with pytest.raises(PluginError, match="search = 'sideways'.*one of linear, doubling"):
        BmcBackend.parse_options({"search": "sideways"})


def test_unknown_option_names_the_known_ones():
    with pytest.raises(PluginError, match=r"no option 'bogus' \(its options: count, flag, label, mode, ratio\)"):
        _Typed.parse_options({"bogus": "1"})


def test_every_declared_option_converts_its_default_and_its_default_as_text():
    from voxcegar.core import plugins
    for cls in plugins.backends().values():
        for k, (_typ, default, _) in cls.options.items():
            assert cls.parse_options({k: default}) == {k: default}, (cls.name, k)
            text = str(default).lower() if isinstance(default, bool) else str(default)
            assert cls.parse_options({k: text}) == {k: default}, (cls.name, k)


# ------------------------------------------------------------------ through the command line


@pytest.mark.parametrize("option,needle", [
    ("state_limit=1.9", "state_limit = '1.9': expected an integer"),
    ("state_limit=lots", "state_limit = 'lots': expected an integer"),
    ("input_limit=", "input_limit = '': expected an integer"),
])
def test_cli_bad_option_value_is_exit_4_one_line(option, needle):
    p = cli("verify", PP / "collision.toml", "--backend", "explicit", "-o", option, "--quiet")
    assert p.returncode == 4, (p.returncode, p.stderr)
    lines = [ln for ln in p.stderr.strip().splitlines() if not ln.startswith("voxcegar: warning")]
    assert len(lines) == 1 and needle in lines[0], p.stderr
    assert "Traceback" not in p.stderr and p.stdout == ""


def test_cli_bad_bool_for_nusmv_is_exit_4():
    require_backend("nusmv")
    p = cli("verify", PP / "collision.toml", "--backend", "nusmv", "-o", "reorder=perhaps", "--quiet")
    assert p.returncode == 4 and "reorder = 'perhaps': expected a boolean" in p.stderr.strip().splitlines()[-1]


def _kept_commands(p) -> str:
    m = re.search(r"kept the checker's files of \d+ check\(s\): (\S+)", p.stderr)
    assert m, p.stderr
    return (Path(m.group(1)) / "commands.cmd").read_text()


@pytest.mark.parametrize("word,on", [("no", False), ("off", False), ("false", False), ("yes", True), ("ON", True)])
def test_cli_reorder_word_reaches_nusmv(word, on):
    # the script NuSMV actually ran says whether reordering was switched on
    require_backend("nusmv")
    p = cli("verify", PP / "collision.toml", "--backend", "nusmv", "--base", 16, "--max", 16,
            "-o", f"reorder={word}", "--keep-files", "--quiet")
    assert p.returncode in (0, 1), p.stderr
    assert ("set dynamic_reorder 1" in _kept_commands(p)) is on
