"""Built-in source: axis-aligned boxes declared in the scenario (closed-closed, exact in rationals)."""

from __future__ import annotations

import numpy as np

from ..grid import rasterize_boxes
from . import Source
from .raster import box_corners, mark_aabbs, mark_box_exact, outside, place_box_exact, slack


class BoxesSource(Source):
    name = "boxes"
    description = "axis-aligned boxes [{min, max, name}] (a voxel is SOLID iff its closed cube meets a box)"
    keys = ("bounds", "resolution")
    part_keys = ()

    def __init__(self, boxes, names, bounds_min=None, bounds_size=None, resolution=None) -> None:
        self.boxes, self.names = boxes, names
        self.bounds_min, self.bounds_size, self.resolution = bounds_min, bounds_size, resolution

    @classmethod
    def parse(cls, c, table, prefix, base_dir, part):  # noqa: ARG003  (signature fixed by Source.parse)
        if not part:
            bounds = c.table(c.required(table, prefix, "bounds"), f"{prefix}.bounds", ("min", "size"))
            bmin = c.coordinate(c.required(bounds, f"{prefix}.bounds", "min"), f"{prefix}.bounds.min")
            bsize = c.length(c.required(bounds, f"{prefix}.bounds", "size"), f"{prefix}.bounds.size")
            resolution = c.pow2(c.required(table, prefix, "resolution"), f"{prefix}.resolution")
        boxes, names = [], []
        for i, b in enumerate(c.list_(table["boxes"], f"{prefix}.boxes")):
            key = f"{prefix}.boxes[{i}]"
            c.table(b, key, ("min", "max", "name"))
            lo = c.coordinate(c.required(b, key, "min"), f"{key}.min")
            hi = c.coordinate(c.required(b, key, "max"), f"{key}.max")
            for axis in range(3):
                if lo[axis] > hi[axis]:
                    raise c.fail(f"{key}.min", list(lo), f"min > max on axis {'xyz'[axis]} (max is {list(hi)})")
            names.append(c.string(b["name"], f"{key}.name") if "name" in b else None)
            boxes.append((lo, hi))
            if part:
                continue
            bhi = tuple(m + bsize for m in bmin)
            if any(lo[a] < bmin[a] or hi[a] > bhi[a] for a in range(3)):
                # An error, not a clip: space outside the grid counts as free, so a declared obstacle
                # reaching out of the bounds would silently lose the part outside.
                over = any(hi[a] > bhi[a] for a in range(3))
                raise c.fail(f"{key}.max" if over else f"{key}.min", list(hi) if over else list(lo),
                             f"the box reaches outside environment.bounds {list(bmin)} .. {list(bhi)}; "
                             f"enlarge the bounds (space outside the grid counts as free)")
        if part:
            return cls(boxes, names)
        return cls(boxes, names, bmin, bsize, resolution)

    def environment_fields(self):
        return {"boxes": self.boxes, "box_names": self.names, "bounds_min": self.bounds_min,
                "bounds_size": self.bounds_size, "resolution": self.resolution}

    def load(self, source=None):
        what = f"{source}: environment" if source else "environment"
        return rasterize_boxes(self.boxes, self.bounds_min, self.bounds_size, self.resolution, what=what), []

    def extent(self, units, place):
        if not self.boxes:
            return None
        pts = np.concatenate([box_corners(lo, hi) for lo, hi in self.boxes]) * units
        w = place.apply(pts)
        return w.min(axis=0), w.max(axis=0)

    def rasterize(self, frame, units, place, out, what):
        ext = self.extent(units, place)
        if ext is not None and outside(frame, *ext):
            from ..grid import GridError
            raise GridError(f"{what}: a placed box reaches outside environment.bounds; enlarge the bounds "
                            f"(space outside the grid counts as free)")
        if place.perm is not None:
            for lo, hi in self.boxes:
                mark_box_exact(out, frame, *place_box_exact(place, units, lo, hi))
            return [f"{what}: {len(self.boxes)} boxes, exact"]
        los, his = [], []
        for lo, hi in self.boxes:
            w = place.apply(box_corners(lo, hi) * units)
            los.append(w.min(axis=0))
            his.append(w.max(axis=0))
        mag = float(np.abs(np.concatenate([los, his])).max())
        mark_aabbs(out, frame, np.array(los), np.array(his), slack(frame, mag))
        return [f"{what}: {len(self.boxes)} rotated boxes, each as its bounding box after rotation"]

    @classmethod
    def sniff(cls, path, head):  # noqa: ARG003  (signature fixed by Source.sniff)
        return False
