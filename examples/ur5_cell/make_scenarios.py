"""Write the UR5 cell's scenarios: the paper's pick-and-place cycle for a UR5 on the mounting plate, in joint space.

The joint waypoints are solved here (damped least squares on this project's forward kinematics: the flange at a
Cartesian target, its z axis pointing down) and written into the TOML files as plain numbers, so the scenarios
are what a user would have: joint waypoints, as MoveIt plans them or a teach pendant records them.

* collision.toml : the part is carried from the middle tray to the right tray without lifting it; the carried
  part (a box in the gripper) clips the middle tray's rim.
* near_miss.toml : the carrying move is lifted to just above the rims: the part passes a few millimetres above
  the middle tray's rim (the height is searched so that the exact clearance is about MISS metres).
* safe.toml      : the carrying move is lifted well clear.

Run: python make_scenarios.py   (needs the arm extra: pip install -e '.[arm]')
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from voxcegar.core.robot.kinematics import link_transforms
from voxcegar.core.robot.urdf import load_arm

HERE = Path(__file__).resolve().parent
MOUNT = {"translate": [0.8, 1.35, 0.79], "rotate": [0.0, 0.0, -1.5708]}
HOME_Q = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
#: the part in the gripper, in the flange's frame (z out of the flange): between the fingers, below the palm
PART = {"min": [-0.02, -0.02, 0.03], "max": [0.02, 0.02, 0.10]}
MISS = 0.004
TARGETS = {"home": (0.80, 1.00, 1.00), "pick_above": (0.75, 0.70, 0.98), "pick": (0.75, 0.70, 0.885),
           "place_above": (1.25, 0.70, 0.98), "place": (1.25, 0.70, 0.885)}


def arm():
    return load_arm(HERE / "ur5.urdf", mount_translate=MOUNT["translate"], mount_rpy=MOUNT["rotate"],
                    ignore_links=["base_link"], source="ur5.urdf")


def solve(a, target, q0) -> np.ndarray:
    """Joint values putting tool0 at ``target`` (metres) pointing down, from ``q0`` (radians)."""
    target = np.asarray(target, dtype=float)

    def err(q):
        T = link_transforms(a, q[None])["tool0"][0]
        return np.concatenate([T[:3, 3] - target, 0.3 * (T[:3, 2] - [0.0, 0.0, -1.0])])

    q = np.asarray(q0, dtype=float)
    for _ in range(200):
        e = err(q)
        J = np.stack([(err(q + 1e-7 * np.eye(6)[i]) - e) / 1e-7 for i in range(6)], axis=1)
        dq = -np.linalg.solve(J.T @ J + 1e-9 * np.eye(6), J.T @ e)
        q = q + dq
        if np.linalg.norm(dq) < 1e-13:
            break
    if np.linalg.norm(err(q)) > 1e-9:
        raise SystemExit(f"no joint solution for {target.tolist()}")
    return np.round(q, 5)


def joints_of(a) -> dict[str, np.ndarray]:
    out, q = {}, np.array(HOME_Q)
    for name, t in TARGETS.items():
        q = solve(a, t, q)
        out[name] = q
    return out


def lifted(a, q, height) -> tuple[np.ndarray, np.ndarray]:
    """(above pick, above place) at flange height ``height`` metres."""
    up1 = solve(a, (0.75, 0.70, height), q["pick"])
    return up1, solve(a, (1.25, 0.70, height), up1)


def fmt(rows) -> str:
    return "[" + ", ".join("[" + ", ".join(f"{v:.5f}" for v in r) + "]" for r in rows) + "]"


def write(name: str, title: str, comment: str, q, carry) -> None:
    text = f"""# {comment}
# Written by make_scenarios.py (joint values in radians, in the URDF's joint order).
name = "{title}"

[environment]
binvox = "../pick_and_place/cell.binvox"

[robot]
urdf = "ur5.urdf"
mount = {{ translate = {MOUNT['translate']}, rotate = {MOUNT['rotate']} }}
ignore_links = ["base_link"]

[[robot.attach]]
name = "part"
link = "tool0"
segments = ["to_place"]
boxes = [{{ min = {PART['min']}, max = {PART['max']} }}]

[motion]
step = 0.01

[[motion.segment]]
name = "to_pick"
joints = {fmt([q['home'], q['pick_above'], q['pick']])}

[[motion.segment]]
name = "to_place"
joints = {fmt(carry)}

[[motion.segment]]
name = "back_home"
joints = {fmt([q['place'], q['place_above'], q['home']])}

[behaviour]
start = "to_pick"
next = {{ to_pick = ["to_place"], to_place = ["back_home"], back_home = ["to_pick"] }}

[verify]
base = 4
max = 256
refine = "all-at-pose"   # every SOLID leaf the arm touches at the pose: far fewer checks than single
"""
    (HERE / name).write_text(text)
    print(f"{name}: written")


def clearance(path: Path) -> float:
    """The exact clearance (metres) of the carrying transfer, sampled (for choosing the near miss only)."""
    from voxcegar.core.loop import problem_from
    from voxcegar.core.scenario import load_scenario
    s = load_scenario(path)
    p = problem_from(s, 256, source=str(path))
    g, b = p.grid, p.body
    seg = s.segments[1].waypoints[1:3]  # the transfer above the trays (not the pick and the place)
    best = np.inf
    for qa, qb in zip(seg[:-1], seg[1:], strict=True):
        for t in np.linspace(0.0, 1.0, 120):
            m = b.exact_at(qa + t * (qb - qa), 0.0, g.occupancy, g.translate, g.voxel_size, horizon=0.02)
            best = min(best, min(f["margin"] for f in m))
    return float(best)


def main() -> None:
    a = arm()
    q = joints_of(a)
    write("collision.toml", "UR5 pick and place, collision",
          "The part is carried to the right tray without lifting it: it clips the middle tray's rim.",
          q, [q["pick"], q["place"]])
    lo, hi = 0.885, 0.98
    for _ in range(9):  # the lift height whose clearance is about MISS
        h = 0.5 * (lo + hi)
        up1, up2 = lifted(a, q, h)
        write("near_miss.toml", "UR5 pick and place, near miss",
              f"The carrying move is lifted just enough: the part passes about {MISS * 1000:.0f} mm above the "
              f"middle tray's rim.", q, [q["pick"], up1, up2, q["place"]])
        c = clearance(HERE / "near_miss.toml")
        print(f"  lift to {h:.4f} m: clearance {c * 1000:.2f} mm", flush=True)
        lo, hi = (h, hi) if c < MISS else (lo, h)
        if abs(c - MISS) < 0.0005:
            break
    write("safe.toml", "UR5 pick and place, safe", "The carrying move is lifted well clear of the rims.",
          q, [q["pick"], q["pick_above"], q["place_above"], q["place"]])


if __name__ == "__main__":
    main()
