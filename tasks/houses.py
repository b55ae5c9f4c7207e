"""Procedural multi-room houses: the suite's stand-in for Gibson / MP3D / HM3D scans.

A house is a pure-data :class:`HouseSpec` (rooms, doorways, furniture, wall pictures and
their textures), generated deterministically from ``(dataset, split, index)`` with
:func:`benchmark.core.seeding.rng`, so every process and machine builds the same scene. No
OpenGL is needed here: ``tasks/world.py`` turns a spec into a MiniWorld world and
``tasks/geometry.py`` into an occupancy grid, from the same numbers.

Layout: a rectangular footprint is cut recursively (binary space partition) into
rectangular rooms; adjacent rooms get doorways along a random spanning tree of the
adjacency graph, plus a few extra doorways that make loops. Each house draws a small
palette of wall/floor textures and a small pool of object types, so textures and object
types repeat across rooms: telling rooms apart needs the details of the goal image
(which objects, where, which picture), not a room colour.

Datasets (docs/architecture.md "Tasks"): ``houses`` (Gibson analog, 3-8 rooms), ``houses-large``
(MP3D analog, 8-15 larger rooms) and ``houses-novel`` (HM3D analog: texture, picture and
object banks that ``houses`` never uses, partly procedurally generated textures).
"""

from __future__ import annotations

import importlib.util
import math
import os
from dataclasses import dataclass

import numpy as np

from benchmark.core.errors import UnknownNameError
from benchmark.core.seeding import rng
from tasks.house_specs import DoorSpec, HouseSpec, RoomSpec, StyleBank

GENERATOR_VERSION = 1
"""Bumped whenever a change alters generated scenes; part of every cache key."""


def miniworld_dir() -> str:
    """MiniWorld's package folder, found without importing it (importing opens a GL window)."""
    spec = importlib.util.find_spec("miniworld")
    if spec is None or spec.origin is None:  # pragma: no cover - a dependency
        raise ModuleNotFoundError("miniworld is not installed")
    return os.path.dirname(spec.origin)


def _portraits() -> tuple[str, ...]:
    folder = os.path.join(miniworld_dir(), "textures", "portraits")
    names = sorted(f[:-4] for f in os.listdir(folder) if f.endswith(".png"))
    return tuple(f"portraits/{n}" for n in names)


BASE_BANK = StyleBank(
    walls=("brick_wall_1", "drywall_1", "stucco_1", "concrete_1", "concrete_2", "wood_planks_1"),
    floors=("floor_tiles_bw_1", "wood_1", "wood_2", "concrete_tiles_1", "asphalt_1"),
    ceilings=("ceiling_tiles_1", "ceiling_tile_noborder_1", "white_1"),
    box_textures=("cardboard_1", "cardboard_2", "wood_1", "metal_grill_1", "marble_1"),
    pictures=(),  # filled from the portraits folder below (first 60 portraits)
    meshes={
        "office_desk": (0.75, 0.85),
        "office_chair": (0.9, 1.05),
        "barrel": (0.8, 1.0),
        "cone": (0.45, 0.6),
        "medkit": (0.35, 0.45),
        "potion": (0.35, 0.5),
    },
    box_colors=("red", "green", "blue"),
)

NOVEL_BANK = StyleBank(
    walls=("cinder_blocks_1", "concrete_3", "rock_1", "gen:wall0", "gen:wall1", "gen:wall2"),
    floors=("marble_2", "grass_1", "concrete_4", "gen:floor0", "gen:floor1"),
    ceilings=("airduct_grate_1", "gen:ceil0"),
    box_textures=("cardboard_3", "cardboard_4", "metal_grill_2", "gen:box0", "gen:box1"),
    pictures=(),  # the remaining portraits plus generated posters
    meshes={
        "duckie": (0.4, 0.6),
        "ball_red": (0.4, 0.6),
        "ball_blue": (0.4, 0.6),
        "building": (0.8, 1.1),
        "tree_pine": (1.0, 1.4),
        "keycard": (0.25, 0.35),
    },
    box_colors=("yellow", "purple", "grey"),
)


def bank(name: str) -> StyleBank:
    """The style bank ``base`` or ``novel`` with its picture list filled in."""
    portraits = _portraits()
    if name == "base":
        return StyleBank(**{**BASE_BANK.__dict__, "pictures": portraits[:60]})
    if name == "novel":
        posters = tuple(f"gen:poster{i}" for i in range(8))
        return StyleBank(**{**NOVEL_BANK.__dict__, "pictures": portraits[60:] + posters})
    raise UnknownNameError("style bank", name, ("base", "novel"))


@dataclass(frozen=True)
class DatasetSpec:
    """A procedural dataset: split sizes and layout parameters."""

    name: str
    splits: dict[str, int]
    rooms: tuple[int, int]
    """Inclusive range of the number of rooms."""
    room_area: tuple[float, float]
    """Range of the mean room area in m^2 (sets the footprint)."""
    min_side: float
    door_width: tuple[float, float]
    bank: str
    description: str
    difficulties: tuple[str, ...] = ("easy", "medium", "hard")
    """The geodesic bins (``tasks.episodes.DIFFICULTIES``) whose episodes fit its scenes."""
    renderer: str = "miniworld"
    """``miniworld`` (``tasks/world.py``) or ``pybullet`` (``tasks/pybullet_world.py``)."""
    scenes_of: str = ""
    """A dataset whose scenes and episodes this one shows unchanged (another renderer)."""


DATASETS: dict[str, DatasetSpec] = {
    "rooms": DatasetSpec(
        "rooms",
        {"train": 72, "val": 14},
        (1, 2),
        (12.0, 20.0),
        2.6,
        (0.9, 1.2),
        "base",
        "the small-world rung below `houses`: 1-2 rooms (train 72 / val 14 scenes); "
        "easy and medium goals only (5-10 m paths do not fit)",
        ("easy", "medium"),
    ),
    "houses": DatasetSpec(
        "houses",
        {"train": 72, "val": 14},
        (3, 8),
        (10.0, 18.0),
        2.6,
        (0.9, 1.2),
        "base",
        "Gibson analog: 3-8 rooms (train 72 / val 14 scenes, as Gibson's ImageNav split)",
    ),
    "houses-large": DatasetSpec(
        "houses-large",
        {"val": 14},
        (8, 15),
        (18.0, 30.0),
        3.4,
        (1.0, 1.4),
        "base",
        "MP3D analog: 8-15 larger rooms, longer paths (cross-domain)",
    ),
    "houses-novel": DatasetSpec(
        "houses-novel",
        {"val": 14},
        (3, 8),
        (10.0, 18.0),
        2.6,
        (0.9, 1.2),
        "novel",
        "HM3D analog: texture/picture/object banks unseen in `houses` (cross-domain)",
    ),
    "houses-pybullet": DatasetSpec(
        "houses-pybullet",
        {"val": 14},
        (3, 8),
        (10.0, 18.0),
        2.6,
        (0.9, 1.2),
        "base",
        "the `houses` val scenes and episodes rendered by pybullet, not MiniWorld (cross-renderer)",
        renderer="pybullet",
        scenes_of="houses",
    ),
}


def scene_source(name: str) -> str:
    """The dataset whose scenes and episodes ``name`` uses (itself unless an alias)."""
    return dataset(name).scenes_of or name


def dataset(name: str) -> DatasetSpec:
    """Look up a dataset by name; unknown names raise a :class:`UnknownNameError`."""
    if name not in DATASETS:
        raise UnknownNameError("dataset", name, DATASETS)
    return DATASETS[name]


def num_scenes(dataset_name: str, split: str) -> int:
    """Number of scenes of a split; unknown datasets or splits raise UnknownNameError."""
    spec = dataset(dataset_name)
    if split not in spec.splits:
        raise UnknownNameError("split", split, spec.splits, where=f"of dataset '{dataset_name}'")
    return spec.splits[split]


def _partition(g: np.random.Generator, n: int, width: float, depth: float, min_side: float):
    """Cut a width x depth rectangle into ``n`` rectangles, or None if it cannot."""
    rects = [(0.0, width, 0.0, depth)]
    while len(rects) < n:
        order = sorted(range(len(rects)), key=lambda i: -_area(rects[i]))
        for i in order:
            x0, x1, z0, z1 = rects[i]
            along_x = (x1 - x0) >= (z1 - z0)
            lo, hi = (x0, x1) if along_x else (z0, z1)
            if hi - lo < 2 * min_side:
                continue
            cut = round(g.uniform(lo + min_side, hi - min_side), 1)
            a, b = (
                ((x0, cut, z0, z1), (cut, x1, z0, z1))
                if along_x
                else ((x0, x1, z0, cut), (x0, x1, cut, z1))
            )
            rects[i : i + 1] = [a, b]
            break
        else:
            return None
    return rects


def _area(r: tuple[float, float, float, float]) -> float:
    return (r[1] - r[0]) * (r[3] - r[2])


def _shared_walls(rects, margin: float, min_len: float):
    """Adjacent pairs: (i, j, axis, value, lo, hi) with an overlap of at least ``min_len``."""
    out = []
    for i, a in enumerate(rects):
        for j in range(i + 1, len(rects)):
            b = rects[j]
            for axis, (a_edges, b_edges, a_span, b_span) in (
                ("x", ((a[0], a[1]), (b[0], b[1]), (a[2], a[3]), (b[2], b[3]))),
                ("z", ((a[2], a[3]), (b[2], b[3]), (a[0], a[1]), (b[0], b[1]))),
            ):
                for va in a_edges:
                    if any(abs(va - vb) < 1e-6 for vb in b_edges):
                        lo = max(a_span[0], b_span[0]) + margin
                        hi = min(a_span[1], b_span[1]) - margin
                        if hi - lo >= min_len:
                            out.append((i, j, axis, va, lo, hi))
    return out


def _layout(spec: DatasetSpec, g: np.random.Generator):
    """Rooms and doors of one house (retries until the rooms are connected)."""
    for _ in range(200):
        n = int(g.integers(spec.rooms[0], spec.rooms[1] + 1))
        area = n * g.uniform(*spec.room_area)
        aspect = g.uniform(1.0, 1.8)
        width, depth = round(math.sqrt(area * aspect), 1), round(math.sqrt(area / aspect), 1)
        rects = _partition(g, n, width, depth, spec.min_side)
        if rects is None:
            continue
        door_w = [float(g.uniform(*spec.door_width)) for _ in range(len(rects) * 2)]
        walls = _shared_walls(rects, margin=0.3, min_len=max(door_w) + 0.05)
        # Random spanning tree (Kruskal in a random order), then extra doors for loops.
        parent = list(range(len(rects)))

        def find(u: int, parent: list[int] = parent) -> int:
            while parent[u] != u:
                parent[u] = parent[parent[u]]
                u = parent[u]
            return u

        doors, extra = [], []
        for k in g.permutation(len(walls)):
            i, j, axis, value, lo, hi = walls[k]
            ri, rj = find(i), find(j)
            if ri != rj:
                parent[ri] = rj
                doors.append(walls[k])
            else:
                extra.append(walls[k])
        if len({find(i) for i in range(len(rects))}) != 1:
            continue
        doors += [w for w in extra if g.random() < 0.25]
        door_specs = []
        for d, (i, j, axis, value, lo, hi) in enumerate(doors):
            w = door_w[d % len(door_w)]
            start = round(g.uniform(lo, hi - w), 2)
            height = round(g.uniform(2.05, 2.25), 2)
            door_specs.append(DoorSpec(i, j, axis, value, start, round(start + w, 2), height))
        return rects, door_specs
    raise RuntimeError(f"could not lay out a house for dataset {spec.name}")  # pragma: no cover


def generate_house(dataset_name: str, split: str, index: int) -> HouseSpec:
    """The house ``index`` of ``dataset/split`` (deterministic; see the module docstring).

    Example:
        >>> a = generate_house("houses", "val", 0)
        >>> a == generate_house("houses", "val", 0), 3 <= len(a.rooms) <= 8
        (True, True)
    """
    spec = dataset(dataset_name)
    if spec.scenes_of:
        return generate_house(spec.scenes_of, split, index)
    count = num_scenes(dataset_name, split)
    if not 0 <= index < count:
        raise UnknownNameError(
            f"scene index of {dataset_name}/{split}", str(index), map(str, range(count))
        )
    g = rng("house", GENERATOR_VERSION, dataset_name, split, index)
    style = bank(spec.bank)
    rects, doors = _layout(spec, g)
    # A small palette per house, so room colours repeat and cannot identify the goal.
    walls = list(g.choice(style.walls, size=min(3, len(style.walls)), replace=False))
    floors = list(g.choice(style.floors, size=2, replace=False))
    ceil = str(g.choice(style.ceilings))
    rooms = tuple(RoomSpec(*r, str(g.choice(walls)), str(g.choice(floors)), ceil) for r in rects)
    house = HouseSpec(
        dataset_name, split, index, round(float(g.uniform(2.6, 3.0)), 2), rooms, tuple(doors)
    )
    from tasks.furnish import furnish  # furnishing needs the occupancy grid (geometry)

    return furnish(house, style, g)


def data_dir() -> str:
    """Where generated data lives: ``$FGBENCH_DATA`` or ``<repo>/data`` (git-ignored)."""
    default = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data")
    return os.environ.get("FGBENCH_DATA", default)
