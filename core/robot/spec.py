"""The ``[robot]`` table of an arm scenario (``urdf = ...``) and its joint-space segments -> an ArmBody.

Keys (issue 10): urdf, packages, mount = {translate, rotate}, ignore_links, padding, spheres (a cuRobo
collision_spheres YAML), clearance, [[robot.attach]] {link, segments, boxes | spheres, name}; voxcegar's own:
cover_radius (metres, the largest cover sphere before refinement, default 0.08) and tool (the link whose origin
reports show as the pose's position; default tool0, else the last link).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .urdf import Shape, pose_matrix

ROBOT_KEYS = ("urdf", "packages", "mount", "ignore_links", "padding", "spheres", "clearance", "attach",
              "cover_radius", "tool")
DEFAULT_COVER_RADIUS = 0.08


def parse_arm(c: Any, robot: dict, base_dir: Path) -> tuple[Any, float, list[dict]]:
    """(the ArmBody without payloads, clearance, the raw attach tables to finish once segments are known)."""
    from .body import ArmBody, Part
    from .urdf import load_arm

    c.table(robot, "robot", ROBOT_KEYS)
    urdf = _file(c, robot["urdf"], "robot.urdf", base_dir)
    packages = {}
    if "packages" in robot:
        pk = c.table(robot["packages"], "robot.packages", tuple(robot["packages"]) if isinstance(robot["packages"], dict) else ())
        for name, folder in pk.items():
            key = f"robot.packages.{name}"
            path = (base_dir / c.string(folder, key, nonempty=True)).resolve()
            if not path.is_dir():
                raise c.fail(key, folder, f"not a folder ({path})")
            packages[name] = path
    translate, rotate = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    if "mount" in robot:
        m = c.table(robot["mount"], "robot.mount", ("translate", "rotate"))
        if "translate" in m:
            translate = c.coordinate(m["translate"], "robot.mount.translate")
        if "rotate" in m:
            rotate = c.point(m["rotate"], "robot.mount.rotate")
    ignore = [c.string(x, f"robot.ignore_links[{i}]", nonempty=True)
              for i, x in enumerate(c.list_(robot.get("ignore_links", []), "robot.ignore_links"))]
    padding = c.length(robot["padding"], "robot.padding", zero=True) if "padding" in robot else 0.0
    clearance = c.length(robot["clearance"], "robot.clearance", zero=True) if "clearance" in robot else 0.0
    cover_radius = (c.length(robot["cover_radius"], "robot.cover_radius") if "cover_radius" in robot
                    else DEFAULT_COVER_RADIUS)
    from .urdf import ArmError
    try:
        arm = load_arm(urdf, packages=packages, mount_translate=translate, mount_rpy=rotate, ignore_links=ignore,
                       source=str(robot["urdf"]))
    except ArmError as exc:  # name the scenario and its key too: the mistake may be in either file
        key = "robot.ignore_links" if "ignore_links" in str(exc) else "robot.urdf"
        raise c.fail(key, robot.get("ignore_links") if key == "robot.ignore_links" else robot["urdf"],
                     str(exc)) from None
    tool = None
    if "tool" in robot:
        tool = c.string(robot["tool"], "robot.tool", nonempty=True)
        if tool != arm.base_link and tool not in {j.child for j in arm.tree}:
            raise c.fail("robot.tool", tool, f"names no link of {urdf.name}")
    parts = [Part(link, link, arm.shapes_of(link)) for link in arm.links]
    given = False
    if "spheres" in robot:
        given = True
        yml = _file(c, robot["spheres"], "robot.spheres", base_dir)
        spheres = _curobo_spheres(c, yml, arm, ignore)
        # the given spheres ARE the collision model: the exact test is on them (padding added to the reach)
        parts = [Part(link, link, [Shape("sphere", link, pose_matrix(tuple(x)), (float(r),))
                                   for x, r in zip(cen, rad, strict=True)])
                 for link, (cen, rad) in spheres.items()]
    attach = [c.table(t, f"robot.attach[{i}]", ("link", "segments", "boxes", "spheres", "name"))
              for i, t in enumerate(c.list_(robot.get("attach", []), "robot.attach"))]
    try:
        body = ArmBody(arm, parts, padding=padding, cover_radius=cover_radius, tool=tool, given_spheres=given)
    except ValueError as exc:  # a cover finer than the limit
        raise c.fail("robot.cover_radius", cover_radius, str(exc)) from None
    return body, clearance, attach


def attach_parts(c: Any, body: Any, attach: list[dict], segment_names: list[str]) -> None:
    """Add the payloads of ``[[robot.attach]]`` to ``body`` (each present on its segments only)."""
    from .body import Part
    from .cells import initial_cells

    links = {j.child for j in body.arm.tree} | {body.arm.base_link}
    for i, t in enumerate(attach):
        key = f"robot.attach[{i}]"
        link = c.string(c.required(t, key, "link"), f"{key}.link", nonempty=True)
        if link not in links:
            raise c.fail(f"{key}.link", link, "names no link of the robot")
        given = [c.string(s, f"{key}.segments[{j}]") for j, s in enumerate(c.list_(c.required(t, key, "segments"),
                                                                                    f"{key}.segments"))]
        segs: list[str] = []
        for j, s in enumerate(given):
            # a tree's segments are a motion node and its target ("Main/Sequence/MoveJ(target=pick)"): the node's
            # path names every target it moves to
            full = [n for n in segment_names if n == s or n.startswith(s + "(")]
            if not full:
                known = ", ".join(repr(n) for n in segment_names[:6]) + (", ..." if len(segment_names) > 6 else "")
                raise c.fail(f"{key}.segments[{j}]", s, f"names no segment (segments: {known})")
            segs += full
        shapes: list[Shape] = []
        for j, b in enumerate(c.list_(t.get("boxes", []), f"{key}.boxes")):
            bk = f"{key}.boxes[{j}]"
            c.table(b, bk, ("min", "max"))
            lo = np.array(c.coordinate(c.required(b, bk, "min"), f"{bk}.min"))
            hi = np.array(c.coordinate(c.required(b, bk, "max"), f"{bk}.max"))
            if np.any(hi <= lo):
                raise c.fail(f"{bk}.max", hi.tolist(), "must exceed min on every axis")
            shapes.append(Shape("box", link, pose_matrix(tuple(0.5 * (lo + hi))), tuple(float(v) for v in hi - lo)))
        for j, s in enumerate(c.list_(t.get("spheres", []), f"{key}.spheres")):
            sk = f"{key}.spheres[{j}]"
            c.table(s, sk, ("center", "radius"))
            cen = c.coordinate(c.required(s, sk, "center"), f"{sk}.center")
            shapes.append(Shape("sphere", link, pose_matrix(cen), (c.length(c.required(s, sk, "radius"),
                                                                             f"{sk}.radius"),)))
        if not shapes:
            raise c.fail(key, "", "give boxes or spheres for the payload")
        name = c.string(t["name"], f"{key}.name", nonempty=True) if "name" in t else f"payload on {link}"
        cells = [(k, lo, hi) for k, sh in enumerate(shapes) for lo, hi in initial_cells(sh, body.cover_radius)]
        body.parts.append(Part(name, link, shapes, frozenset(segs), cells))
    body._index()


def _file(c: Any, value: Any, key: str, base_dir: Path) -> Path:
    path = base_dir / c.string(value, key, nonempty=True)
    if not path.is_file():
        raise c.fail(key, value, f"no such file ({path})")
    return path


def _curobo_spheres(c: Any, path: Path, arm: Any, ignore: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """cuRobo's collision_spheres YAML ({link: [{center: [x, y, z], radius: r}, ...]}, possibly under a
    ``collision_spheres`` key) -> link -> (centres (k, 3), radii (k,)) in the link frame."""
    import yaml
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise c.fail("robot.spheres", str(path.name), f"cannot read as YAML: {exc}") from None
    if isinstance(doc, dict) and "collision_spheres" in doc:
        doc = doc["collision_spheres"]
    if not isinstance(doc, dict) or not doc:
        raise c.fail("robot.spheres", str(path.name), "must map link names to lists of {center, radius}")
    links = {j.child for j in arm.tree} | {arm.base_link}
    out = {}
    for link, items in doc.items():
        key = f"robot.spheres[{link!r}]"
        if link not in links:
            raise c.fail(key, link, f"names no link of the robot ({path.name})")
        if link in ignore:
            continue
        cen, rad = [], []
        for j, sp in enumerate(c.list_(items, key)):
            c.table(sp, f"{key}[{j}]", ("center", "radius"))
            cen.append(c.coordinate(c.required(sp, f"{key}[{j}]", "center"), f"{key}[{j}].center"))
            r = c.number(c.required(sp, f"{key}[{j}]", "radius"), f"{key}[{j}].radius")
            if r <= 0:  # cuRobo marks unused slots with a negative radius
                cen.pop()
                continue
            rad.append(r)
        if rad:
            out[link] = (np.asarray(cen, dtype=float).reshape(-1, 3), np.asarray(rad, dtype=float))
    return out
