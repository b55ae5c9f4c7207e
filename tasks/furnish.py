"""Furniture, objects and wall pictures for a house layout (see ``tasks/houses.py``).

Objects are MiniWorld meshes, coloured boxes and textured boxes, drawn from a per-house
pool of a few types so that the same types repeat in several rooms. Placement is by
rejection sampling: an object must lie inside its room clear of the walls, must not
overlap another object, and must keep out of a zone around every doorway (so a doorway
is never blocked). Finally the occupancy grid checks that every room is still reachable
from every other; objects that cut a room off are dropped, newest first.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tasks.geometry import AGENT_RADIUS, OccupancyGrid, clearance, wall_segments
from tasks.house_specs import MESH_RADIUS_PER_HEIGHT as _MESH_R
from tasks.house_specs import HouseSpec, ObjectSpec, PictureSpec, StyleBank

DOOR_KEEPOUT = 0.55
"""Free margin (m) kept around a doorway's ends, beyond the object's own radius."""


def _object_pool(style: StyleBank, g: np.random.Generator) -> list[tuple[str, str]]:
    """4-6 (kind, name) object types for one house: they repeat across its rooms."""
    types = [("mesh", m) for m in style.meshes]
    types += [("box", c) for c in style.box_colors]
    types += [("tbox", t) for t in style.box_textures]
    picks = g.choice(len(types), size=int(g.integers(4, 7)), replace=False)
    return [types[int(k)] for k in picks]


def _make_object(kind: str, name: str, style: StyleBank, g: np.random.Generator):
    if kind == "mesh":
        height = float(g.uniform(*style.meshes[name]))
        return (0.0, round(height, 3), 0.0), round(_MESH_R[name] * height, 4)
    sx, sy, sz = (round(float(v), 2) for v in g.uniform([0.35, 0.3, 0.35], [0.9, 1.2, 0.9]))
    return (sx, sy, sz), round(math.hypot(sx, sz) / 2, 4)


def _door_points(house: HouseSpec) -> np.ndarray:
    """Points along every doorway (its ends and middle) to keep objects away from."""
    pts = []
    for d in house.doors:
        for t in (d.lo, (d.lo + d.hi) / 2, d.hi):
            pts.append((d.value, t) if d.axis == "x" else (t, d.value))
    return np.asarray(pts).reshape(-1, 2)


def furnish(house: HouseSpec, style: StyleBank, g: np.random.Generator) -> HouseSpec:
    """Return ``house`` with objects and pictures placed (deterministic given ``g``)."""
    segs = wall_segments(house)
    doors = _door_points(house)
    pool = _object_pool(style, g)
    objects: list[ObjectSpec] = []
    for ri, room in enumerate(house.rooms):
        area = (room.max_x - room.min_x) * (room.max_z - room.min_z)
        for _ in range(int(g.integers(1, 3) + area // 5)):
            kind, name = pool[int(g.integers(len(pool)))]
            size, radius = _make_object(kind, name, style, g)
            against_wall = kind != "mesh" or name == "office_desk"
            for _attempt in range(40):
                x, z = _sample_in_room(room, radius, against_wall, g)
                circles = np.asarray([(o.x, o.z, o.radius) for o in objects]).reshape(-1, 3)
                # Clear of walls, of the other objects (with room for the agent between
                # objects that are not touching), and of the doorways.
                if clearance(np.array([[x, z]]), segs, np.empty((0, 3)))[0] < radius + 0.02:
                    continue
                if (
                    len(circles)
                    and np.min(np.hypot(circles[:, 0] - x, circles[:, 1] - z) - circles[:, 2])
                    < radius + 0.05
                ):
                    continue
                if len(doors) and np.min(np.hypot(doors[:, 0] - x, doors[:, 1] - z)) < (
                    radius + DOOR_KEEPOUT + AGENT_RADIUS
                ):
                    continue
                angle = float(g.uniform(-math.pi, math.pi))
                objects.append(
                    ObjectSpec(
                        kind, name, round(x, 3), round(z, 3), round(angle, 4), size, radius, ri
                    )
                )
                break
    pictures = _pictures(house, style, g)
    furnished = dataclasses.replace(house, objects=tuple(objects), pictures=pictures)
    while objects and not _rooms_connected(furnished):
        objects.pop()
        furnished = dataclasses.replace(house, objects=tuple(objects), pictures=pictures)
    return furnished


def _sample_in_room(room, radius: float, against_wall: bool, g: np.random.Generator):
    lo_x, hi_x = room.min_x + radius + 0.03, room.max_x - radius - 0.03
    lo_z, hi_z = room.min_z + radius + 0.03, room.max_z - radius - 0.03
    x, z = float(g.uniform(lo_x, hi_x)), float(g.uniform(lo_z, hi_z))
    if against_wall:  # furniture stands along a wall, leaving the room's middle open
        side = int(g.integers(4))
        x = (lo_x, hi_x)[side] if side < 2 else x
        z = (lo_z, hi_z)[side - 2] if side >= 2 else z
    return x, z


def _pictures(house: HouseSpec, style: StyleBank, g: np.random.Generator):
    """1-3 pictures per room, on wall parts without a doorway."""
    segs = wall_segments(house)
    out = []
    for room in house.rooms:
        walls = [  # (point on wall at parameter t, inward facing dir, length)
            (lambda t, r=room: (r.max_x, r.min_z + t), math.pi, room.max_z - room.min_z),
            (lambda t, r=room: (r.min_x, r.min_z + t), 0.0, room.max_z - room.min_z),
            (lambda t, r=room: (r.min_x + t, r.min_z), -math.pi / 2, room.max_x - room.min_x),
            (lambda t, r=room: (r.min_x + t, r.max_z), math.pi / 2, room.max_x - room.min_x),
        ]
        for _ in range(int(g.integers(1, 4))):
            point, facing, length = walls[int(g.integers(4))]
            width = round(float(g.uniform(0.5, 0.9)), 2)
            t = float(g.uniform(width, length - width))
            x, z = point(t)
            # Skip spots in front of a doorway: the picture would float in the opening.
            if clearance(np.array([[x, z]]), segs, np.empty((0, 3)))[0] > 1e-6:
                continue
            ends = [point(t - width / 2), point(t + width / 2)]
            if clearance(np.asarray(ends), segs, np.empty((0, 3))).max() > 1e-6:
                continue
            tex = str(g.choice(style.pictures))
            y = round(float(g.uniform(1.3, 1.6)), 2)
            out.append(PictureSpec(tex, round(x, 3), y, round(z, 3), facing, width))
    return tuple(out)


def _rooms_connected(house: HouseSpec) -> bool:
    """Whether every room has navigable cells in the one largest free component."""
    grid = OccupancyGrid.build(house)
    rows, cols = np.nonzero(grid.navigable)
    xs = grid.x0 + (cols + 0.5) * grid.cell
    zs = grid.z0 + (rows + 0.5) * grid.cell
    for r in house.rooms:
        inside = (xs > r.min_x) & (xs < r.max_x) & (zs > r.min_z) & (zs < r.max_z)
        area = (r.max_x - r.min_x - 2 * AGENT_RADIUS) * (r.max_z - r.min_z - 2 * AGENT_RADIUS)
        # Most of each room's free floor must be reachable, not just a sliver by the door.
        free_in_room = grid.free[
            max(0, int((r.min_z - grid.z0) / grid.cell)) : int((r.max_z - grid.z0) / grid.cell),
            max(0, int((r.min_x - grid.x0) / grid.cell)) : int((r.max_x - grid.x0) / grid.cell),
        ].sum()
        if inside.sum() < 0.9 * free_in_room or inside.sum() * grid.cell**2 < 0.25 * area:
            return False
    return True
