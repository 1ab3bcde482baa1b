"""Third-party plugins through the same hooks the built-ins use."""

import pytest

from conftest import EXAMPLES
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
    capabilities = frozenset({"proof", "shortest"})
    preferred_encoding = "boxes"
    calls = 0

    def check(self, model, *, timeout=None, progress=None) -> CheckResult:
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


def test_inline_backend_and_strategy_run_the_loop(third_party):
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


def test_unknown_and_unavailable_backends_fail_at_selection(monkeypatch):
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
