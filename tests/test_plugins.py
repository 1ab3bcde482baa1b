"""Third-party plugins through the same hooks the built-ins use."""

import pytest

from conftest import EXE, EXAMPLES
from voxcegar.core import plugins
from voxcegar.core.backend import Backend
from voxcegar.core.hookspecs import hookimpl
from voxcegar.core.refine import RefinePlan, Refiner
from voxcegar.core.result import CheckResult, Verdict
from workflow import verify

COLLISION = EXAMPLES / "pick_and_place" / "collision.toml"


class Counting(Backend):
    """A third-party backend: delegates to the explicit one and counts its calls."""

    name = "counting"
    capabilities = frozenset({"proof", "shortest", "inputs", "choice"})
    preferred_encoding = "boxes"
    calls = 0

    def check(self, model, *, timeout=None, progress=None) -> CheckResult:  # noqa: ARG002  (signature fixed by Backend.check)
        type(self).calls += 1
        res = plugins.get_backend("explicit")().check(model, timeout=timeout)
        res.backend = self.name
        return res


class TwoLevels(Refiner):
    """A third-party strategy: split the hit leaf and then the child holding the probe."""

    name = "two-levels"

    def plan(self, ctx):
        a, cex = ctx.abstraction, ctx.counterexample
        leaf = cex.leaf
        if leaf.res >= a.max_res:
            return RefinePlan(real=True)
        out = [leaf]
        if 2 * leaf.res < a.max_res:
            s = a.max_res // (2 * leaf.res)
            out.append(type(leaf)(2 * leaf.res, tuple(v // s for v in cex.probe_voxel)))
        return RefinePlan(out)


class ThirdParty:
    @hookimpl
    def register_backends(self, register):
        register(Counting)

    @hookimpl
    def register_refiners(self, register):
        register(TwoLevels)


class Clash:
    @hookimpl
    def register_backends(self, register):
        class Fake(Counting):
            name = "explicit"
        register(Fake)


@pytest.fixture
def third_party():
    obj = ThirdParty()
    plugins.pm.register(obj, "third-party-test")
    yield
    plugins.pm.unregister(obj)


@pytest.mark.usefixtures("third_party")
def test_inline_backend_and_strategy_run_the_loop():
    assert "counting" in plugins.backends() and "two-levels" in plugins.refiners()
    Counting.calls = 0
    o = verify(COLLISION, base=4, max_res=64, backend="counting", refine="two-levels")
    ref = verify(COLLISION, base=4, max_res=64)
    assert o.verdict is Verdict.UNSAFE and o.counterexample.length == ref.counterexample.length
    assert Counting.calls == len(o.iterations)
    assert len(o.iterations) < len(ref.iterations)  # two levels at a time needs fewer checks
    # the refinement plan of the strategy was applied: both levels appear
    assert any(len(it.refined) == 2 for it in o.iterations)


def test_duplicate_names_are_refused():
    obj = Clash()
    plugins.pm.register(obj, "clash-test")
    try:
        with pytest.raises(plugins.PluginError, match="explicit"):
            plugins.backends()
    finally:
        plugins.pm.unregister(obj)


def test_unknown_and_unavailable_backends_fail_at_selection():
    with pytest.raises(plugins.PluginError, match="registered:"):
        plugins.get_backend("no-such-backend")

    class Missing(Counting):
        name = "missing-binary"

        @classmethod
        def availability(cls):
            return False, "binary not found on PATH"

    class Reg:
        @hookimpl
        def register_backends(self, register):
            register(Missing)

    obj = Reg()
    plugins.pm.register(obj, "missing-test")
    try:
        with pytest.raises(plugins.PluginError, match="binary not found"):
            plugins.get_backend("missing-binary")
    finally:
        plugins.pm.unregister(obj)


def test_builtins_register_through_the_hooks():
    names = {n for n, _ in plugins.pm.list_name_plugin()}
    assert {"voxcegar.backends.explicit", "voxcegar.plugins.refiners", "voxcegar.core.encode"} <= names


# ------------------------------------------------------------------ errors inside plugins (issue 8, section 3)

import importlib  # noqa: E402
import importlib.metadata  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import textwrap  # noqa: E402
from pathlib import Path  # noqa: E402

from voxcegar.core import cli  # noqa: E402



def _registered(obj, name):
    plugins.pm.register(obj, name)
    return obj


@pytest.fixture
def inline():
    """Register plugin objects by hand for one test: ``inline(obj, "name")``; unregistered afterwards."""
    done = []

    def add(obj, name):
        plugins.pm.register(obj, name)
        done.append(obj)
        return obj

    yield add
    for obj in done:
        if plugins.pm.is_registered(obj):
            plugins.pm.unregister(obj)


class Raising:
    @hookimpl
    def register_refiners(self, register):  # noqa: ARG002  (the hook's signature; this plugin fails before registering)
        raise RuntimeError("the strategy table is corrupt")


class Nameless:
    @hookimpl
    def register_refiners(self, register):
        class NoName(Refiner):
            def plan(self, ctx):  # noqa: ARG002  (signature fixed by Refiner.plan)
                return RefinePlan(real=True)
        register(NoName)


class PlanRaises(Refiner):
    name = "plan-raises"

    def plan(self, ctx):  # noqa: ARG002  (signature fixed by Refiner.plan)
        raise ZeroDivisionError("a bug in the strategy")


class RegistersPlanRaises:
    @hookimpl
    def register_refiners(self, register):
        register(PlanRaises)


def test_a_hook_that_raises_names_the_plugin(inline):
    inline(Raising(), "raising-test")
    with pytest.raises(plugins.PluginError) as exc:
        plugins.refiners()
    msg = str(exc.value)
    assert "'raising-test'" in msg and "registered directly" in msg and "register_refiners" in msg
    assert "RuntimeError: the strategy table is corrupt" in msg
    assert isinstance(exc.value.__cause__, RuntimeError)
    assert "explicit" in plugins.backends()  # the other hooks still work


def test_a_class_without_a_name_names_the_plugin(inline):
    inline(Nameless(), "nameless-test")
    with pytest.raises(plugins.PluginError, match="'nameless-test'.*without a name"):
        plugins.refiners()


def test_duplicate_names_name_both_plugins(inline):
    inline(Clash(), "clash-test")
    with pytest.raises(plugins.PluginError) as exc:
        plugins.backends()
    msg = str(exc.value)
    assert "backend name 'explicit'" in msg
    assert "built-in plugin voxcegar.backends.explicit" in msg and "'clash-test'" in msg


def test_cli_exit_4_with_one_line_naming_the_plugin(inline, capsys):
    inline(Raising(), "raising-test")
    for argv in (["plugins"], ["verify", str(COLLISION), "--max", "8", "--quiet"]):
        assert cli.main(argv) == 4
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "'raising-test'" in err, err
        assert "internal error" not in err and "Traceback" not in err


def test_origin_names_built_ins_and_third_parties(inline):
    assert plugins.origin(plugins.get_refiner("single")) == "strategy 'single' (built-in)"
    assert plugins.origin(plugins.get_backend("explicit")()) == "backend 'explicit' (built-in)"  # an instance too
    assert plugins.origin(plugins.get_encoding("table")) == "encoding 'table' (built-in)"
    assert plugins.is_builtin(plugins.get_refiner("deep"))
    inline(ThirdParty(), "third-party-test")
    assert plugins.origin(TwoLevels) == ("strategy 'two-levels' from plugin 'third-party-test' "
                                         "(registered directly, not from an installed package)")
    assert plugins.origin(Counting()).startswith("backend 'counting' from plugin 'third-party-test'")
    assert not plugins.is_builtin(TwoLevels)

    class Stray(Refiner):
        name = "stray"
    assert "not registered" in plugins.origin(Stray) and "Stray" in plugins.origin(Stray)


def test_failure_wraps_an_error_raised_inside_a_plugin_method(inline):
    inline(RegistersPlanRaises(), "plan-raises-test")
    strategy = plugins.get_refiner("plan-raises")()
    try:
        strategy.plan(None)
    except ZeroDivisionError as exc:
        err = plugins.failure(strategy, "plan", exc)
    assert isinstance(err, plugins.PluginError)
    assert str(err) == ("strategy 'plan-raises' from plugin 'plan-raises-test' (registered directly, not from an "
                        "installed package) failed in plan(): ZeroDivisionError: a bug in the strategy")
    assert cli._classify(err)[0] == 4


def test_availability_that_raises_is_a_plugin_error(inline):
    class Broken(Counting):
        name = "broken-availability"

        @classmethod
        def availability(cls):
            raise OSError("probe crashed")

    class Reg:
        @hookimpl
        def register_backends(self, register):
            register(Broken)

    inline(Reg(), "broken-availability-test")
    with pytest.raises(plugins.PluginError, match="backend 'broken-availability' from plugin "
                                                  "'broken-availability-test'.*availability.*probe crashed"):
        plugins.get_backend("broken-availability")


# ------------------------------------------------------------------ through real installed distributions

def _dist(root: Path, dist: str, version: str, ep_name: str, module: str, source: str) -> Path:
    """An installed distribution as pip leaves it: NAME-VERSION.dist-info (METADATA, entry_points.txt) and the
    module, in a folder put on sys.path."""
    root.mkdir(parents=True, exist_ok=True)
    info = root / f"{dist.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    (info / "entry_points.txt").write_text(f"[voxcegar]\n{ep_name} = {module}\n")
    (root / f"{module}.py").write_text(textwrap.dedent(source))
    return root


GOOD = """
    from voxcegar.core.hookspecs import hookimpl
    from voxcegar.core.refine import RefinePlan, Refiner

    class Mine(Refiner):
        name = "{name}"
        def plan(self, ctx):
            return RefinePlan(real=True)

    @hookimpl
    def register_refiners(register):
        register(Mine)
"""


@pytest.fixture
def site(tmp_path, monkeypatch, entry_points):
    """Plant distributions on sys.path, load entry points from them only, forget the modules afterwards."""
    modules = []

    def plant(*specs):
        for i, (dist, version, ep_name, module, source) in enumerate(specs):
            root = _dist(tmp_path / f"site{len(modules)}_{i}", dist, version, ep_name, module, source)
            monkeypatch.syspath_prepend(str(root))
            modules.append(module)
        importlib.invalidate_caches()
        entry_points(",".join(s[2] for s in specs))
        return tmp_path

    yield plant
    for m in modules:
        sys.modules.pop(m, None)


def test_entry_point_plugin_origin_names_its_distribution(site):
    site(("voxcegar-mine", "0.3.1", "mine", "vx_test_mine", GOOD.format(name="mine-strategy")))
    cls = plugins.get_refiner("mine-strategy")
    assert cls.__module__ == "vx_test_mine"
    assert plugins.origin(cls) == "strategy 'mine-strategy' from voxcegar-mine 0.3.1"
    assert plugins.describe_plugin("mine") == "plugin 'mine' from voxcegar-mine 0.3.1"


def test_a_plugin_that_fails_to_import_names_itself_and_its_distribution(site):
    site(("voxcegar-broken", "2.0", "broken", "vx_test_broken", "import no_such_module_anywhere_x\n"))
    with pytest.raises(plugins.PluginError) as exc:
        plugins.refiners()
    msg = str(exc.value)
    assert "plugin 'broken'" in msg and "voxcegar-broken 2.0" in msg and "cannot be imported" in msg
    assert "no_such_module_anywhere_x" in msg
    with pytest.raises(plugins.PluginError, match="voxcegar-broken 2.0"):  # again, not a half-loaded manager
        plugins.backends()


def test_a_plugin_whose_hook_raises_names_its_distribution(site):
    site(("voxcegar-hookfail", "1.2.3", "hookfail", "vx_test_hookfail", """
        from voxcegar.core.hookspecs import hookimpl

        @hookimpl
        def register_backends(register):
            raise KeyError("no such table")
    """))
    with pytest.raises(plugins.PluginError, match=r"plugin 'hookfail' from voxcegar-hookfail 1\.2\.3 failed in "
                                                  r"register_backends: KeyError"):
        plugins.backends()


def test_a_plugin_with_a_bad_hook_signature_cannot_be_registered(site):
    site(("voxcegar-badsig", "0.1", "badsig", "vx_test_badsig", """
        from voxcegar.core.hookspecs import hookimpl

        @hookimpl
        def register_backends(register, extra):
            pass
    """))
    with pytest.raises(plugins.PluginError, match="plugin 'badsig'.*voxcegar-badsig 0.1.*cannot be registered"):
        plugins.backends()


def test_two_packages_declaring_one_plugin_name_are_both_named(site):
    site(("voxcegar-first", "1.0", "same", "vx_test_first", GOOD.format(name="first")),
         ("voxcegar-second", "2.0", "same", "vx_test_second", GOOD.format(name="second")))
    with pytest.raises(plugins.PluginError) as exc:
        plugins.refiners()
    msg = str(exc.value)
    assert "'same'" in msg and "voxcegar-first 1.0" in msg and "voxcegar-second 2.0" in msg


def test_two_packages_registering_one_strategy_name_are_both_named(site):
    site(("voxcegar-one", "1.0", "one", "vx_test_one", GOOD.format(name="shared-name")),
         ("voxcegar-two", "2.0", "two", "vx_test_two", GOOD.format(name="shared-name")))
    with pytest.raises(plugins.PluginError) as exc:
        plugins.refiners()
    msg = str(exc.value)
    assert "strategy name 'shared-name'" in msg and "voxcegar-one 1.0" in msg and "voxcegar-two 2.0" in msg


def test_cli_process_with_a_broken_installed_plugin_is_exit_4(tmp_path):
    root = _dist(tmp_path / "site", "voxcegar-broken", "2.0", "broken", "vx_test_broken_cli",
                 "raise RuntimeError('boom at import')\n")
    cmd = [str(EXE)] if EXE.exists() else [sys.executable, "-m", "voxcegar.core.cli"]
    env = {k: v for k, v in __import__("os").environ.items() if k != "VOXCEGAR_PLUGINS"}
    env["PYTHONPATH"] = str(root)
    p = subprocess.run(cmd + ["plugins"], capture_output=True, text=True, env=env, timeout=120,
                       stdin=subprocess.DEVNULL)
    assert p.returncode == 4, p.stderr
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and "voxcegar-broken 2.0" in err[0] and "boom at import" in err[0], p.stderr
    # VOXCEGAR_PLUGINS without it: the broken package is not loaded, the command works
    p = subprocess.run(cmd + ["plugins"], capture_output=True, text=True, env={**env, "VOXCEGAR_PLUGINS": ""},
                       timeout=120, stdin=subprocess.DEVNULL)
    assert p.returncode == 0, p.stderr


def test_tests_do_not_load_installed_entry_points(tmp_path, monkeypatch, entry_points):
    import os
    assert os.environ.get("VOXCEGAR_PLUGINS") == ""  # set by conftest before any test runs
    root = _dist(tmp_path / "site", "voxcegar-dev-installed", "9.9", "devplug", "vx_test_devplug",
                 GOOD.format(name="dev-strategy"))
    monkeypatch.syspath_prepend(str(root))
    importlib.invalidate_caches()
    assert "devplug" in {ep.name for ep in importlib.metadata.entry_points(group="voxcegar")}
    try:
        plugins.reset()
        assert "dev-strategy" not in plugins.refiners()
        assert {n for n, _ in plugins.pm.list_name_plugin()} == set(plugins.DEFAULT_PLUGINS)
        entry_points()  # a test that asks gets them
        assert "dev-strategy" in plugins.refiners()
        assert plugins.origin(plugins.get_refiner("dev-strategy")) == "strategy 'dev-strategy' from " \
            "voxcegar-dev-installed 9.9"
    finally:
        sys.modules.pop("vx_test_devplug", None)


# ------------------------------------------------------------------ the conftest helpers (issue 8, section 4)

HELPERS = """
import pytest
from conftest import need

def test_missing_optional_module():
    need("no_such_module_for_voxcegar_tests")

def test_missing_shared_data(shared_data):
    pass

def test_present_optional_module():
    assert need("numpy").__name__ == "numpy"

def test_own_modules_are_not_optional():
    with pytest.raises(ValueError, match="not optional"):
        need("voxcegar.core.sweep")
"""


@pytest.mark.parametrize("ci,want", [(None, "2 passed, 2 skipped"), ("true", "1 failed, 2 passed, 1 error")])
def test_need_and_shared_data_skip_locally_and_fail_under_ci(tmp_path, ci, want):
    """The real conftest, copied where ../shared is absent, in a pytest process of its own."""
    import os
    import shutil
    shutil.copy(Path(__file__).with_name("conftest.py"), tmp_path / "conftest.py")
    (tmp_path / "test_helpers.py").write_text(HELPERS)
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if ci:
        env["CI"] = ci
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir", str(tmp_path),
                        str(tmp_path / "test_helpers.py")], capture_output=True, text=True, env=env, cwd=tmp_path,
                       timeout=300, stdin=subprocess.DEVNULL)
    assert want in p.stdout, p.stdout + p.stderr
    assert p.returncode == (1 if ci else 0)
    if ci:  # the fixture fails in setup (an error), the helper in the test (a failure): both fail the run
        assert "every optional part .ci/run installs must be present" in p.stdout
        assert "During handling" not in p.stdout


def test_capabilities_drive_selection():
    """A backend lacking what is required fails at selection, naming what it lacks (pySMT's factory style)."""
    from voxcegar.core.backend import INPUTS, LOOP_NEEDS, PROOF, SHORTEST
    assert plugins.get_backend("explicit", requires={PROOF, SHORTEST, INPUTS}).name == "explicit"
    with pytest.raises(plugins.PluginError, match="lacks shortest"):
        _select_lacking(SHORTEST)  # nuxmv (IC3) declares no shortest counterexamples
    for name in ("explicit", "bmc", "nusmv"):
        assert LOOP_NEEDS <= plugins.backends()[name].capabilities


def _select_lacking(cap):
    from voxcegar.core import plugins as p
    for name, cls in sorted(p.backends().items()):
        if cap not in cls.capabilities:
            return p.get_backend(name, requires={cap})
    pytest.skip(f"every registered backend has {cap}")
