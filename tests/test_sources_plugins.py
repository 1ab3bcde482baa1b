"""Sources are plugins: built-ins register through register_sources; a third-party source (registered
inline, as an entry point would) owns its keys, validation, loader and info."""

from __future__ import annotations

import numpy as np
import pytest

from voxcegar.core import plugins
from voxcegar.core.environment import load_grid
from voxcegar.core.hookspecs import hookimpl
from voxcegar.core.scenario import ScenarioError, load_scenario
from voxcegar.core.sources import Source, sniff
from voxcegar.core.sources.raster import mark_box_exact


class Cube(Source):
    name = "cube"
    description = "one cube, centre and side (a test plugin)"
    keys = ("bounds", "resolution", "side")
    part_keys = ("side",)

    def __init__(self, centre, side):
        self.centre, self.side = centre, side

    @classmethod
    def parse(cls, c, table, prefix, base_dir, part):  # noqa: ARG003  (signature fixed by Source.parse)
        return cls(c.coordinate(table["cube"], f"{prefix}.cube"), c.length(c.required(table, prefix, "side"), f"{prefix}.side"))

    def extent(self, units, place):
        lo = np.asarray(self.centre) - self.side / 2
        return place.apply(lo[None] * units)[0], place.apply((lo + self.side)[None] * units)[0]

    def rasterize(self, frame, units, place, out, what):
        from fractions import Fraction
        lo, hi = self.extent(units, place)
        mark_box_exact(out, frame, [Fraction(float(v)) for v in lo], [Fraction(float(v)) for v in hi])
        return [f"{what}: a cube"]


class Plugin:
    @hookimpl
    def register_sources(self, register):
        register(Cube)


@pytest.fixture
def cube_plugin():
    p = Plugin()
    plugins.pm.register(p, "test-cube")
    yield
    plugins.pm.unregister(name="test-cube")


def test_builtins_register_through_the_hook():
    assert {"binvox", "npy", "boxes", "mesh", "pointcloud", "octomap"} <= set(plugins.sources())
    assert plugins.origin(plugins.sources()["octomap"]) == "source 'octomap' (built-in)"


@pytest.mark.usefixtures("cube_plugin")
def test_a_third_party_source_in_a_scenario(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[environment]\nbounds = {min = [0, 0, 0], size = 1}\nresolution = 8\n'
                 '[[environment.part]]\ncube = [0.5, 0.5, 0.5]\nside = 0.25\n'
                 '[robot]\nradius = 0.01\n[motion]\nstep = 0.1\n'
                 '[[motion.segment]]\nname = "s"\nwaypoints = [[0.05, 0.05, 0.05], [0.05, 0.05, 0.15]]\n')
    g, notes = load_grid(load_scenario(f).environment, str(f))
    # [0.375, 0.625] ends on voxel faces (3 x 0.125, 5 x 0.125): closed-closed, voxels 2..5 (a face contact counts)
    assert g.occupancy[2:6, 2:6, 2:6].all() and g.solid == 64
    assert "origin" not in str(notes)
    f.write_text(f.read_text().replace("side = 0.25", "side = -1"))
    with pytest.raises(ScenarioError, match=r"environment.part\[0\].side = -1: must be positive"):
        load_scenario(f)


def test_an_unknown_key_names_the_source(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[environment]\noctomap = "x.bt"\nmargin = 1\n[robot]\nradius = 0.01\n[motion]\nstep = 0.1\n'
                 '[[motion.segment]]\nname = "s"\nwaypoints = [[0, 0, 0], [0, 0, 1]]\n')
    with pytest.raises(ScenarioError, match="unknown key for a octomap environment"):
        load_scenario(f)


@pytest.mark.usefixtures("cube_plugin")
def test_two_plugins_claiming_a_source_name_is_a_plugin_error():
    class Again:
        @hookimpl
        def register_sources(self, register):
            class Other(Cube):
                pass
            register(Other)
    plugins.pm.register(Again(), "test-cube-2")
    try:
        with pytest.raises(plugins.PluginError, match="two plugins register the source name 'cube'"):
            plugins.sources()
    finally:
        plugins.pm.unregister(name="test-cube-2")


def test_info_sniffs_by_content(tmp_path):
    p = tmp_path / "noext"
    p.write_bytes(b"# Octomap OcTree binary file\nid OcTree\nsize 0\nres 0.1\ndata\n")
    assert sniff(p).name == "octomap"
