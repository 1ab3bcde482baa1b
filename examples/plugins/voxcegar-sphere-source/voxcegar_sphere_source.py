"""voxcegar plugin: the environment source ``sphere`` (a solid ball).

``sphere = [x, y, z]`` (the centre, in the part's units) and ``radius``; in an ``[[environment.part]]`` (or
the single form with ``place``) it takes ``units`` and ``place`` like every source. voxcegar finds this
module through the entry point ``sphere = "voxcegar_sphere_source"`` in the group ``voxcegar`` (see
pyproject.toml) and calls its ``register_sources`` hook.

Conservative: a voxel is SOLID when its closed cube meets the closed ball, decided with the ball grown by
a float-error bound (so a ball exactly tangent to a voxel face marks that voxel too).
"""

from __future__ import annotations

import math

import numpy as np

from voxcegar.core.grid import GridError
from voxcegar.core.hookspecs import hookimpl
from voxcegar.core.sources import Source


class SphereSource(Source):
    name = "sphere"
    description = "a solid ball: sphere = [x, y, z] (centre) and radius (a third-party example)"
    keys = ("radius",)
    part_keys = ("radius",)

    def __init__(self, centre, radius) -> None:
        self.centre, self.radius = np.asarray(centre, dtype=float), float(radius)

    @classmethod
    def parse(cls, c, table, prefix, base_dir, part):
        centre = c.coordinate(table[cls.name], f"{prefix}.{cls.name}")
        radius = c.positive(c.required(table, prefix, "radius"), f"{prefix}.radius")
        return cls(centre, radius)

    def _placed(self, units, place):
        return place.apply(self.centre[None] * units)[0], self.radius * units

    def extent(self, units, place):
        c, r = self._placed(units, place)
        return c - r, c + r

    def rasterize(self, frame, units, place, out, what):
        c, r = self._placed(units, place)
        v, t, n = frame.voxel, np.asarray(frame.translate, dtype=float), frame.resolution
        grow = r + 1e-9 * (r + float(np.abs(c).max()) + frame.size)   # float-error bound
        lo = np.floor((c - grow - t) / v).astype(int)
        hi = np.ceil((c + grow - t) / v).astype(int)
        if (lo < 0).any() or (hi > n).any():
            raise GridError(f"{what}: the sphere (centre {c.tolist()}, radius {r:g} m) reaches outside "
                            f"environment.bounds")
        axes = [np.arange(lo[a], hi[a]) for a in range(3)]
        # per axis, the distance from the centre to each voxel's closed interval
        d = [np.maximum(0.0, np.maximum(t[a] + axes[a] * v - c[a], c[a] - (t[a] + (axes[a] + 1) * v)))
             for a in range(3)]
        dist2 = d[0][:, None, None] ** 2 + d[1][None, :, None] ** 2 + d[2][None, None, :] ** 2
        hit = dist2 <= grow * grow
        out[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] |= hit
        return [f"{what}: sphere radius {r:g} m, {int(hit.sum())} voxels SOLID"]


@hookimpl
def register_sources(register):
    register(SphereSource)
