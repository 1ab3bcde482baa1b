"""Built-in source: triangle meshes (STL, OBJ, PLY meshes...: trimesh), voxelised by core/mesh.py."""

from __future__ import annotations

import numpy as np

from ..grid import GridError, check_memory, grid_memory_limit
from . import UNITS, Source
from .raster import outside

_MESH_UNITS = tuple(UNITS)


class MeshSource(Source):
    name = "mesh"
    description = "a triangle mesh (trimesh): every voxel a triangle touches, and a closed mesh's inside"
    keys = ("units", "resolution", "bounds", "fill")
    part_keys = ("fill",)
    suffixes = (".stl", ".obj", ".off", ".glb", ".gltf", ".3mf", ".dae")

    def __init__(self, path, units="m", resolution=None, bounds_min=None, bounds_size=None, fill=True) -> None:
        self.path, self.units, self.resolution = path, units, resolution
        self.bounds_min, self.bounds_size, self.fill = bounds_min, bounds_size, fill
        self._tri = None

    @classmethod
    def parse(cls, c, table, prefix, base_dir, part):
        from ..scenario import _env_path
        path = _env_path(c, table["mesh"], f"{prefix}.mesh", base_dir)
        fill = table.get("fill", True)
        if not isinstance(fill, bool):
            raise c.fail(f"{prefix}.fill", fill, f"must be true or false, got {type(fill).__name__}")
        if part:
            return cls(path, fill=fill)
        units = c.string(table.get("units", "m"), f"{prefix}.units")
        if units not in _MESH_UNITS:
            raise c.fail(f"{prefix}.units", units, f"unknown unit; allowed: {', '.join(_MESH_UNITS)}")
        resolution = c.pow2(c.required(table, prefix, "resolution"), f"{prefix}.resolution")
        bmin = bsize = None
        if "bounds" in table:
            bounds = c.table(table["bounds"], f"{prefix}.bounds", ("min", "size"))
            bmin = c.coordinate(c.required(bounds, f"{prefix}.bounds", "min"), f"{prefix}.bounds.min")
            bsize = c.length(c.required(bounds, f"{prefix}.bounds", "size"), f"{prefix}.bounds.size")
        elif resolution < 4:
            raise c.fail(f"{prefix}.resolution", resolution,
                         "must be at least 4 without environment.bounds (the default cube is padded by one voxel)")
        return cls(path, units, resolution, bmin, bsize, fill)

    def environment_fields(self):
        return {"path": self.path, "units": self.units, "bounds_min": self.bounds_min,
                "bounds_size": self.bounds_size, "resolution": self.resolution, "fill": self.fill}

    def load(self, source=None):  # noqa: ARG002  (signature fixed by Source.load)
        from ..mesh import voxelize_mesh  # trimesh is imported only for mesh environments
        grid, notes = voxelize_mesh(self.path, self.units or "m", self.resolution, self.bounds_min,
                                    self.bounds_size, True if self.fill is None else self.fill)
        return grid, [f"{self.path}: {n}" for n in notes]

    def _triangles(self):
        if self._tri is None:
            from ..mesh import _load
            trimesh, mesh = _load(str(self.path))
            tri = np.asarray(mesh.triangles, dtype=float)
            if not np.all(np.isfinite(tri)):
                raise GridError(f"{self.path}: the mesh has non-finite vertex coordinates")
            self._tri = (trimesh, tri)
        return self._tri

    def extent(self, units, place):
        _, tri = self._triangles()
        w = place.apply(tri.reshape(-1, 3) * units)
        return w.min(axis=0), w.max(axis=0)

    def rasterize(self, frame, units, place, out, what):
        from ..mesh import _closed, interior_voxels, surface_voxels
        trimesh, tri = self._triangles()
        n = frame.resolution
        check_memory(out.size + 4 * tri.nbytes + 400 * (1 << 18), f"{what}: {len(tri)} triangles at {n}^3")
        w = place.apply(tri.reshape(-1, 3) * units).reshape(-1, 3, 3)
        if outside(frame, w.reshape(-1, 3).min(axis=0), w.reshape(-1, 3).max(axis=0)):
            raise GridError(f"{what}: the placed mesh (bounding box {_fmt(w.reshape(-1, 3).min(axis=0))} .. "
                            f"{_fmt(w.reshape(-1, 3).max(axis=0))} m) reaches outside environment.bounds; "
                            f"enlarge the bounds (space outside the grid counts as free)")
        t = np.asarray(frame.translate, dtype=float)
        tv = (w - t) / frame.voxel
        # rounding of units, of the rotation (3-term dot products) and translation, of - t and of / v
        err = 16 * 2.0 ** -53 * (np.abs(tri).max(axis=(1, 2)) * units * 3 + np.abs(place.translate).max()
                                 + float(np.abs(t).max()) + frame.size) / frame.voxel
        before = int(np.count_nonzero(out))
        surface_voxels(tv, n, occ=out, vertex_error=err)
        notes = [f"{what}: {self.path.name}: {len(tri)} triangles, surface voxelised conservatively"]
        if self.fill:
            if _closed(trimesh, tri):
                interior_voxels(tv, n, occ=out, memory_limit=grid_memory_limit(), what=f"{what}: fill = true")
                notes.append(f"{what}: watertight: interior filled")
            else:
                notes.append(f"warning: {what}: the mesh is not watertight, so its interior is not filled "
                             f"(surface voxels only)")
        notes.append(f"{what}: {int(np.count_nonzero(out)) - before} voxels added")
        return notes

    @classmethod
    def sniff(cls, path, head):  # noqa: ARG003  (signature fixed by Source.sniff)
        return path.suffix.lower() in cls.suffixes

    @classmethod
    def info(cls, path):
        from ..mesh import _closed, _load
        trimesh, mesh = _load(str(path))
        tri = np.asarray(mesh.triangles, dtype=float)
        lo, hi = tri.reshape(-1, 3).min(axis=0), tri.reshape(-1, 3).max(axis=0)
        unit = getattr(mesh, "units", None)
        return {"format": f"mesh ({path.suffix.lstrip('.').lower()})", "triangles": int(len(tri)),
                "bbox": [lo.tolist(), hi.tolist()], "watertight": bool(_closed(trimesh, tri)),
                "unit": (f"{unit} (from the file)" if unit else
                         "m assumed (the file states none; set units in the scenario: m, mm, cm, inch)"),
                "solid_extent": [lo.tolist(), hi.tolist()],
                "note": "the SOLID voxels of a mesh cover its bounding box (the triangles' extent, in the "
                        "unit assumed), grown to the voxels it touches at the resolution chosen"}


def _fmt(v) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in np.asarray(v).tolist()) + "]"
