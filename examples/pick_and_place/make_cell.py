"""Generate the pick-and-place cell of the paper's running example as binvox files.

Box primitives (metres, z up) in a 1.6 m cube, rasterised conservatively at 256^3:
a table, the robot's mounting plate, a red tray in the middle and one on the right,
a raised tray on a pedestal, and a blue open-top box with thin walls.
`cell.binvox` is the nominal cell; `cell_near_miss.binvox` has the mounting plate
raised (the paper's near-miss scenario). With trimesh installed it also writes the
nominal cell as a mesh, `cell.stl` (one closed box per primitive), for the mesh
environment. Run: python make_cell.py
"""

from __future__ import annotations

from pathlib import Path

from voxcegar.core.binvox import write_binvox
from voxcegar.core.grid import rasterize_boxes

RES = 256
ORIGIN = (0.0, 0.0, 0.0)
SIDE = 1.6
TABLE_TOP = 0.753


def tray(x0: float, y0: float, x1: float, y1: float, z0: float, wall: float = 0.01,
         rim: float = 0.04) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    """A tray: a 1 cm base and four rims ``rim`` high."""
    z1 = z0 + rim
    return [((x0, y0, z0), (x1, y1, z0 + 0.01)),
            ((x0, y0, z0), (x0 + wall, y1, z1)), ((x1 - wall, y0, z0), (x1, y1, z1)),
            ((x0, y0, z0), (x1, y0 + wall, z1)), ((x0, y1 - wall, z0), (x1, y1, z1))]


def cell(plate_top: float) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    boxes = [((0.05, 0.05, 0.703), (1.55, 1.55, TABLE_TOP))]                      # table top
    boxes += [((x, y, 0.0), (x + 0.06, y + 0.06, 0.703)) for x in (0.06, 1.48) for y in (0.06, 1.48)]
    boxes += [((0.603, 1.153, TABLE_TOP), (1.003, 1.553, plate_top))]             # mounting plate
    boxes += tray(0.603, 0.553, 0.903, 0.853, TABLE_TOP)                           # middle red tray
    boxes += tray(1.103, 0.553, 1.403, 0.853, TABLE_TOP)                           # right red tray
    boxes += [((0.153, 0.153, TABLE_TOP), (0.453, 0.453, 0.903))]                 # pedestal
    boxes += tray(0.133, 0.133, 0.473, 0.473, 0.903, rim=0.03)                     # raised tray
    # blue open-top box, 1 cm walls and floor, rim at 1.003 m
    bx0, by0, bx1, by1, bz1 = 0.203, 0.853, 0.453, 1.103, 1.003
    boxes += [((bx0, by0, TABLE_TOP), (bx1, by1, TABLE_TOP + 0.01)),
              ((bx0, by0, TABLE_TOP), (bx0 + 0.01, by1, bz1)), ((bx1 - 0.01, by0, TABLE_TOP), (bx1, by1, bz1)),
              ((bx0, by0, TABLE_TOP), (bx1, by0 + 0.01, bz1)), ((bx0, by1 - 0.01, TABLE_TOP), (bx1, by1, bz1))]
    return boxes


def write_stl(boxes: list, path: Path) -> None:
    """The boxes as one binary STL of closed, outward-facing boxes (they may overlap)."""
    import trimesh
    parts = []
    for lo, hi in boxes:
        lo, hi = [float(v) for v in lo], [float(v) for v in hi]
        b = trimesh.creation.box(extents=[h - l for l, h in zip(lo, hi)])
        b.apply_translation([(l + h) / 2 for l, h in zip(lo, hi)])
        parts.append(b)
    trimesh.util.concatenate(parts).export(path)


def main() -> None:
    here = Path(__file__).resolve().parent
    for name, plate_top in (("cell.binvox", 0.790), ("cell_near_miss.binvox", 0.8265)):
        grid = rasterize_boxes(cell(plate_top), ORIGIN, SIDE, RES)
        write_binvox(grid, here / name)
        print(f"{name}: {RES}^3, {grid.solid} solid voxels")
    try:
        write_stl(cell(0.790), here / "cell.stl")
        print(f"cell.stl: {len(cell(0.790))} boxes")
    except ImportError:
        print("cell.stl: skipped (pip install trimesh)")


if __name__ == "__main__":
    main()
