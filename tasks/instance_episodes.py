"""Instance ImageNav episodes: one object instance as the goal, shown by a goal image.

Modelled on habitat-lab's InstanceImageNav task and the IIN dataset (Krantz et al. 2022,
"Instance-Specific Image Goal Navigation"; docs/reference.md §2). The goal is one object
of a house (``HouseSpec.objects``), not a pose:

* **Eligible instances.** An object can be a goal only if its category (mesh name, or
  ``<colour or texture>_box``) has another instance in the house, in another room when
  the house has more than one (so the goal is the instance, not the category: the
  distractors are listed in the episode), and it has at least :data:`MIN_VIEW_POINTS`
  view points.
* **View points** (habitat's ``ObjectViewLocation``): navigable cells within
  :data:`VIEW_RADIUS` of the instance's footprint with a clear line of sight to its centre
  (no wall in between), on a lattice of :data:`VIEW_LATTICE` cells. Success is STOP within
  1 m (geodesic) of any view point; SPL is against the geodesic distance to the nearest.
* **Goal images** (habitat's ``InstanceImageGoal``): a camera at a navigable point 0.5-2.5
  m from the footprint with line of sight, yaw towards the instance plus a jitter of up to
  0.3 half-FOV, height U(0.8, 1.5) m, pitch U(-5, 5) deg, HFOV U(60, 120) deg (the paper's
  supp. text on its perturbed goal cameras, as the IIN dataset). A pose is kept only if the
  instance covers at least :data:`MIN_FRAME_COVERAGE` of the frame, measured by rendering
  at :data:`COVERAGE_SIZE` px with and without the instance (``HouseWorld.instance_views``,
  occlusion included); rejected poses are resampled. :data:`IMAGES_PER_INSTANCE` images per
  instance; an episode picks one (``goal_image_id``).

Episodes carry habitat's instance-ImageNav fields: ``goal_object_id``, ``goal_image_id``,
``object_category``, and ``goals[0]`` with ``object_id``, ``object_category``,
``position`` (the instance's centre), ``view_points`` (``agent_state.position`` and
``rotation``), ``image_goals`` (``position`` [x, height, z], ``rotation`` (the yaw
quaternion), ``pitch`` (deg; habitat folds it into ``rotation``), ``hfov``,
``image_dimensions``, ``frame_coverage``) and ``distractors``. Bins, groups of
:data:`tasks.episodes.GROUP` episodes per goal and the json.gz files are ImageNav's
(``tasks/episodes.py``, ``kind="instance"``). Generation renders (EGL), ~2 s per scene.
"""

from __future__ import annotations

import math

import numpy as np

from benchmark.core.errors import UnknownNameError
from benchmark.core.seeding import rng
from tasks import episode_format as E
from tasks.geometry import OccupancyGrid, wall_segments
from tasks.house_specs import HouseSpec, ObjectSpec, scene_id
from tasks.houses import dataset, generate_house, num_scenes

VERSION = E.KINDS["instance"][1]
"""Instance episode files' version (their folder): 2 has one geodesic field per instance,
to the largest bin, so a file's episodes do not depend on how many were asked for (1 cut
it at the first bin that used the instance: its medium/hard episodes could differ)."""
SEED_VERSION = 1
"""Part of every episode seed; unchanged by version 2, whose easy episodes equal 1's."""
DATASETS = ("houses", "houses-large", "houses-novel")
VIEW_RADIUS = 1.0
"""View points lie within this distance (m) of the instance's footprint (habitat: 1 m)."""
VIEW_LATTICE = 3
"""View points are kept on every 3rd cell in both directions (0.15 m)."""
MIN_VIEW_POINTS = 3
MIN_FRAME_COVERAGE = 0.05
"""Share of the goal image's pixels that must show the instance. At 64 px that is ~200
pixels: enough to recognise the object. IIN filters on frame coverage as well; its threshold
is for 512 px HM3D renders and is not transferable."""
COVERAGE_SIZE = 128
IMAGES_PER_INSTANCE = 3
CAMERA_DISTANCE = (0.5, 2.5)
"""Distance (m) of a goal camera from the instance's footprint."""


def category(obj: ObjectSpec) -> str:
    """An object's category: the mesh name, or ``<colour or texture>_box``."""
    return obj.name if obj.kind == "mesh" else f"{obj.name}_box"


def heading_to(src, dst) -> float:
    """MiniWorld heading (``dir``) that looks from (x, z) ``src`` towards ``dst``: forward is
    (cos dir, -sin dir) in (x, z)."""
    return math.atan2(-(dst[1] - src[1]), dst[0] - src[0])


def line_of_sight(points: np.ndarray, target, segs: np.ndarray) -> np.ndarray:
    """Per point, whether the segment to ``target`` crosses no wall segment."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    t = np.asarray(target, dtype=np.float64)
    clear = np.ones(len(p), dtype=bool)

    def cross(o, a, b):  # z-component of (a - o) x (b - o), broadcast over points
        return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
            b[..., 0] - o[..., 0]
        )

    for a, b in segs:
        d1, d2 = cross(a, b, p), cross(a, b, t[None])
        d3, d4 = cross(p, t[None], a[None]), cross(p, t[None], b[None])
        clear &= ~((d1 * d2 < 0) & (d3 * d4 < 0))
    return clear


def view_point_cells(house: HouseSpec, grid: OccupancyGrid, obj: ObjectSpec) -> np.ndarray:
    """(K, 2) navigable (row, col) cells that are view points of ``obj`` (lattice-thinned)."""
    rows, cols = np.nonzero(grid.navigable)
    keep = (rows % VIEW_LATTICE == 0) & (cols % VIEW_LATTICE == 0)
    rows, cols = rows[keep], cols[keep]
    xs, zs = grid.x0 + (cols + 0.5) * grid.cell, grid.z0 + (rows + 0.5) * grid.cell
    near = np.hypot(xs - obj.x, zs - obj.z) - obj.radius <= VIEW_RADIUS
    rows, cols, xs, zs = rows[near], cols[near], xs[near], zs[near]
    seen = line_of_sight(np.stack([xs, zs], 1), (obj.x, obj.z), wall_segments(house))
    return np.stack([rows[seen], cols[seen]], 1)


def eligible(house: HouseSpec, grid: OccupancyGrid) -> dict[int, tuple[np.ndarray, list[int]]]:
    """Goal candidates: object index -> (view point cells, distractor indices)."""
    out = {}
    for i, obj in enumerate(house.objects):
        others = [j for j, o in enumerate(house.objects) if j != i and category(o) == category(obj)]
        if len(house.rooms) > 1:
            others = [j for j in others if house.objects[j].room != obj.room]
        if not others:
            continue
        cells = view_point_cells(house, grid, obj)
        if len(cells) >= MIN_VIEW_POINTS:
            out[i] = (cells, others)
    return out


_WORLD = None


def _world():
    """This process's renderer for coverage checks (one GL context, made on first use)."""
    global _WORLD
    if _WORLD is None:
        from tasks.world import make_world

        _WORLD = make_world(COVERAGE_SIZE)
    return _WORLD


def goal_images(house: HouseSpec, grid: OccupancyGrid, index: int, seed_key: tuple) -> list[dict]:
    """Up to :data:`IMAGES_PER_INSTANCE` goal-image cameras of object ``index`` that pass the
    coverage check (fewer if 6 batches of 8 candidate poses do not yield them)."""
    obj = house.objects[index]
    pts = grid.navigable_points()
    dist = np.hypot(pts[:, 0] - obj.x, pts[:, 1] - obj.z) - obj.radius
    cand = pts[(dist >= CAMERA_DISTANCE[0]) & (dist <= CAMERA_DISTANCE[1])]
    cand = cand[line_of_sight(cand, (obj.x, obj.z), wall_segments(house))]
    if not len(cand):
        return []
    g = rng("instance-goal-images", *seed_key, index)  # no version: as in version 1
    world = _world()
    world.load(house, tuple(cand[0]), 0.0)
    kept: list[dict] = []
    for _batch in range(6):
        cams = []
        for _ in range(8):
            x, z = (float(v) for v in cand[int(g.integers(len(cand)))])
            hfov = float(g.uniform(60.0, 120.0))
            jitter = float(g.uniform(-0.3, 0.3)) * math.radians(hfov) / 2
            cams.append(
                dict(
                    pos=(x, z),
                    direction=heading_to((x, z), (obj.x, obj.z)) + jitter,
                    height=float(g.uniform(0.8, 1.5)),
                    pitch=float(g.uniform(-5, 5)),
                    hfov=hfov,
                )
            )
        for cam, (_img, mask) in zip(cams, world.instance_views(index, cams), strict=True):
            coverage = float(mask.mean())
            if coverage >= MIN_FRAME_COVERAGE and len(kept) < IMAGES_PER_INSTANCE:
                (x, z), yaw = (
                    cam["pos"],
                    math.atan2(math.sin(cam["direction"]), math.cos(cam["direction"])),
                )
                kept.append(
                    {
                        "position": [round(x, 4), round(cam["height"], 4), round(z, 4)],
                        "rotation": E.yaw_quaternion(yaw),
                        "pitch": round(cam["pitch"], 3),
                        "hfov": round(cam["hfov"], 3),
                        "image_dimensions": [COVERAGE_SIZE, COVERAGE_SIZE],
                        "frame_coverage": round(coverage, 4),
                    }
                )
        if len(kept) >= IMAGES_PER_INSTANCE:
            break
    return kept


def _goal(house: HouseSpec, grid: OccupancyGrid, index: int, cells, distractors, images):
    obj = house.objects[index]
    points = []
    for i, j in cells:
        x, z = grid.center(int(i), int(j))
        points.append(
            {
                "agent_state": {
                    "position": [round(x, 4), 0.0, round(z, 4)],
                    "rotation": E.yaw_quaternion(heading_to((x, z), (obj.x, obj.z))),
                }
            }
        )
    return {
        "object_id": index,
        "object_category": category(obj),
        "position": [obj.x, round(obj.size[1] / 2, 4), obj.z],
        "radius": E.SUCCESS_RADIUS,
        "view_points": points,
        "image_goals": images,
        "distractors": distractors,
    }


def goal_scenes(dataset_name: str, scene_split: str, root: str | None = None) -> list[int]:
    """The scenes of a split that have an eligible goal instance (a few have none: no
    category recurs in another room), cached as ``scenes.json`` beside the episode files."""
    import json
    import os
    from pathlib import Path

    from benchmark.core.runs import atomic_write_bytes

    folder = Path(E.episode_path(dataset_name, scene_split, 0, root, "instance")).parent
    path = folder / "scenes.json"
    if os.path.exists(path):
        return [int(i) for i in json.loads(path.read_text())]
    scenes = []
    for i in range(num_scenes(dataset_name, scene_split)):
        house = generate_house(dataset_name, scene_split, i)
        if eligible(house, OccupancyGrid.build(house)):
            scenes.append(i)
    atomic_write_bytes(path, json.dumps(scenes).encode())
    return scenes


def _cell_centres(grid: OccupancyGrid, cells: np.ndarray) -> np.ndarray:
    return np.stack(
        [grid.x0 + (cells[:, 1] + 0.5) * grid.cell, grid.z0 + (cells[:, 0] + 0.5) * grid.cell], 1
    )


def check_dataset(dataset_name: str) -> None:
    """Raise a one-line error unless the dataset has multi-room houses (a same-category
    distractor in another room needs them; 3 of ``rooms``' 14 val scenes have none)."""
    if dataset_name not in DATASETS:
        dataset(dataset_name)  # unknown: the generic error lists every dataset
        raise UnknownNameError(
            "dataset",
            dataset_name,
            DATASETS,
            where="for instance ImageNav (multi-room houses only)",
        )


def scene_episodes(dataset_name: str, split: str, index: int, per_difficulty: int) -> list[dict]:
    """The first ``per_difficulty`` instance episodes of each difficulty in one scene."""
    check_dataset(dataset_name)
    scene_split, sampler = E.resolve_split(dataset_name, split)
    if sampler != "a":
        raise UnknownNameError(
            "split",
            split,
            list(dataset(dataset_name).splits),
            where="for instance ImageNav (no split-B sampler)",
        )
    house = generate_house(dataset_name, scene_split, index)
    grid = OccupancyGrid.build(house)
    pts = grid.navigable_points()
    rows, cols = np.nonzero(grid.navigable)
    cands = eligible(house, grid)
    if not cands:  # no goal here: the split's scene list leaves it out (goal_scenes)
        return []
    reach = max(E.DIFFICULTIES[d][1] for d in dataset(dataset_name).difficulties) + 0.5
    sid = scene_id(dataset_name, scene_split, index)
    goals: dict[int, dict | None] = {}  # object index -> goal dict (None: no goal image)
    fields: dict[int, np.ndarray] = {}
    out = []
    for difficulty in dataset(dataset_name).difficulties:
        lo, hi = E.DIFFICULTIES[difficulty]
        for group in range(math.ceil(per_difficulty / E.GROUP)):
            key = (SEED_VERSION, dataset_name, split, index, difficulty, group)
            g = rng("instance-episodes", *key)
            order = sorted(cands)
            starts, pick = None, None
            for k in g.permutation(len(order)):
                pick = order[int(k)]
                if pick not in goals:
                    cells, distractors = cands[pick]
                    images = goal_images(house, grid, pick, (dataset_name, scene_split, index))
                    goals[pick] = (
                        _goal(house, grid, pick, cells, distractors, images)
                        if len(images)
                        else None
                    )
                if goals[pick] is None:
                    continue
                if pick not in fields:
                    fields[pick] = grid.field_to_cells(cands[pick][0], limit=reach)
                vals = fields[pick][rows, cols]
                views = _cell_centres(grid, cands[pick][0])
                starts = E.pick_starts(g, vals, pts, views, lo, hi, "a", E.GROUP)
                if starts is not None:
                    break
            if starts is None:
                raise RuntimeError(f"no {difficulty} instance episodes fit in scene {sid}")
            goal = goals[pick]
            yaws = g.uniform(-math.pi, math.pi, size=E.GROUP)
            image_ids = g.integers(len(goal["image_goals"]), size=E.GROUP)
            for k, s in enumerate(starts):
                j = group * E.GROUP + k
                if j >= per_difficulty:
                    break
                out.append(
                    {
                        "episode_id": f"{index:03d}-{difficulty}-{j:05d}",
                        "scene_id": sid,
                        "start_position": [
                            round(float(pts[s, 0]), 4),
                            0.0,
                            round(float(pts[s, 1]), 4),
                        ],
                        "start_rotation": E.yaw_quaternion(float(yaws[k])),
                        "goal_object_id": f"{sid}_{pick}",
                        "goal_image_id": int(image_ids[k]),
                        "object_category": goal["object_category"],
                        "goals": [goal],
                        "info": {
                            "geodesic_distance": round(float(vals[s]), 4),
                            "euclidean_distance": round(
                                float(np.hypot(*(views - pts[s]).T).min()), 4
                            ),
                            "difficulty": difficulty,
                            "sampler": sampler,
                        },
                    }
                )
    return out
