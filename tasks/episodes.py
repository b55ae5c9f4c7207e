"""ImageNav episodes: samplers, geodesic difficulty bins and ``json.gz`` files.

Episodes use habitat's ImageNav/PointNav field layout (docs/reference.md §2): ``episode_id``,
``scene_id``, ``start_position`` [x, y, z], ``start_rotation`` and ``goals[0].rotation``
as quaternions [x, y, z, w] of a yaw about +y (MiniWorld's heading ``dir``; positions in
MiniWorld coordinates, y up, floor at 0), ``goals[0].position``/``radius`` and
``info.geodesic_distance``/``info.difficulty``.

Difficulty bins (supp. "Dataset details"): easy 1.5-3 m, medium 3-5 m, hard 5-10 m of
geodesic distance. Sampler ``a`` (split A, Mem-Aug's style) rejects near-straight
episodes as habitat's generator does: when geodesic/euclidean < 1.1 an episode is kept
with probability ``20 (ratio - 0.98)^2`` (``habitat/datasets/pointnav``). Sampler ``b``
(split B, NRNS's style) draws half "straight" (ratio < 1.1) and half "curved" episodes
with another seed. Episode split names: ``train``, ``val`` (sampler a) and ``val-b``.

Every episode depends only on its own (dataset, split, scene, difficulty, group) seed, where
a group is :data:`GROUP` consecutive episodes that share one goal position (one geodesic
field), so a file of ``n`` episodes is a prefix of a file of ``m > n``. Files are per scene:
``<data>/episodes/v<VERSION>/<dataset>/<split>/<scene>.json.gz``.

The same files, bins and prefix rule serve other episode *kinds*: ``kind="instance"``
(instance ImageNav, ``tasks/instance_episodes.py``) has its own generator and folder
(``<data>/instance-episodes/v<VERSION>/...``); every function below takes ``kind``.
"""

from __future__ import annotations

import functools
import math
import multiprocessing as mp
import os
from collections.abc import Iterable

import numpy as np

from benchmark.core.errors import UnknownNameError, UsageError
from benchmark.core.seeding import rng
from tasks.episode_format import DIFFICULTIES as DIFFICULTIES
from tasks.episode_format import GROUP as GROUP
from tasks.episode_format import KINDS as KINDS
from tasks.episode_format import RATIO_THRESHOLD as RATIO_THRESHOLD
from tasks.episode_format import REQUIRED_KEYS as REQUIRED_KEYS
from tasks.episode_format import SUCCESS_RADIUS as SUCCESS_RADIUS
from tasks.episode_format import episode_path as episode_path
from tasks.episode_format import pick_starts as pick_starts
from tasks.episode_format import quaternion_yaw as quaternion_yaw
from tasks.episode_format import read_episodes as read_episodes
from tasks.episode_format import resolve_split as resolve_split
from tasks.episode_format import write_episodes as write_episodes
from tasks.episode_format import xyz
from tasks.episode_format import yaw_quaternion as yaw_quaternion
from tasks.geometry import OccupancyGrid, view_wall_distance, wall_segments
from tasks.house_specs import parse_scene_id, scene_id
from tasks.houses import data_dir, dataset, generate_house, scene_source

VERSION = KINDS["imagenav"][1]
"""The ImageNav episode sampler's version (with the house generator's, in the file path)."""


def scene_episodes(dataset_name: str, split: str, index: int, per_difficulty: int) -> list[dict]:
    """The first ``per_difficulty`` episodes of each difficulty in one scene."""
    scene_split, sampler = resolve_split(dataset_name, split)
    house = generate_house(dataset_name, scene_split, index)
    grid = OccupancyGrid.build(house)
    pts = grid.navigable_points()
    rows, cols = np.nonzero(grid.navigable)
    out = []
    for difficulty in dataset(dataset_name).difficulties:
        lo, hi = DIFFICULTIES[difficulty]
        for group in range(math.ceil(per_difficulty / GROUP)):
            g = rng("episodes", VERSION, dataset_name, split, index, difficulty, group)
            starts = None
            for _attempt in range(200):
                goal = pts[int(g.integers(len(pts)))]
                vals = grid.field(goal, limit=hi + 0.5)[rows, cols]
                starts = pick_starts(g, vals, pts, goal, lo, hi, sampler, GROUP)
                if starts is not None:
                    break
            if starts is None:
                raise RuntimeError(f"no {difficulty} episodes fit in scene {house.scene_id}")
            yaws = g.uniform(-math.pi, math.pi, size=(GROUP, 2))
            for k, s in enumerate(starts):
                j = group * GROUP + k
                if j >= per_difficulty:
                    break
                euclid = float(math.hypot(pts[s, 0] - goal[0], pts[s, 1] - goal[1]))
                info = {
                    "geodesic_distance": round(float(vals[s]), 4),
                    "euclidean_distance": round(euclid, 4),
                    "difficulty": difficulty,
                    "sampler": sampler,
                }
                if sampler == "b":
                    info["path_type"] = (
                        "straight" if vals[s] / euclid < RATIO_THRESHOLD else "curved"
                    )
                out.append(
                    {
                        "episode_id": f"{index:03d}-{difficulty}-{j:05d}",
                        "scene_id": scene_id(dataset_name, scene_split, index),
                        "start_position": xyz(pts[s]),
                        "start_rotation": yaw_quaternion(float(yaws[k, 0])),
                        "goals": [
                            {
                                "position": xyz(goal),
                                "rotation": yaw_quaternion(float(yaws[k, 1])),
                                "radius": SUCCESS_RADIUS,
                            }
                        ],
                        "info": info,
                    }
                )
    return out


def _kind(kind: str):
    """The episode generator of an episode kind."""
    if kind == "imagenav":
        return scene_episodes
    if kind == "instance":
        from tasks import instance_episodes as IE  # renders (coverage checks): lazy

        return IE.scene_episodes
    raise UnknownNameError("episode kind", kind, tuple(KINDS))


def _generate_one(job: tuple[str, str, int, int, str, str]) -> int:
    dataset_name, split, index, per, root, kind = job
    generate = _kind(kind)
    write_episodes(
        episode_path(dataset_name, split, index, root, kind),
        generate(dataset_name, split, index, per),
        per,
    )
    return 3 * per


def ensure_episodes(
    dataset_name: str,
    split: str,
    per_difficulty: int,
    scenes: Iterable[int] | None = None,
    *,
    workers: int = 1,
    progress: bool = True,
    root: str | None = None,
    kind: str = "imagenav",
) -> None:
    """Generate the per-scene files that are missing or hold fewer episodes than needed."""
    dataset_name = scene_source(dataset_name)  # another renderer's alias: the same episodes
    scene_split, _ = resolve_split(dataset_name, split)
    scenes = range(dataset(dataset_name).splits[scene_split]) if scenes is None else scenes
    jobs = []
    for index in scenes:
        path = episode_path(dataset_name, split, index, root, kind)
        if not os.path.exists(path) or read_episodes(path)[0] < per_difficulty:
            jobs.append((dataset_name, split, index, per_difficulty, root or data_dir(), kind))
    if not jobs:
        return
    from tqdm import tqdm

    label = "episodes" if kind == "imagenav" else f"{kind} episodes"
    bar = tqdm(
        total=len(jobs), desc=f"{label} {dataset_name}/{split}", unit="scene", disable=not progress
    )
    if workers > 1 and len(jobs) > 1:
        # spawn/forkserver, never fork: fork hangs once a process has rendered
        # (docs/reference.md §7).
        with mp.get_context("forkserver").Pool(min(workers, len(jobs))) as pool:
            for n in pool.imap_unordered(_generate_one, jobs):
                bar.update(1)
                bar.set_postfix(episodes=n)
    else:
        for job in jobs:
            bar.set_postfix(episodes=_generate_one(job))
            bar.update(1)
    bar.close()


def load_scene(dataset_name: str, split: str, index: int, per_difficulty: int, **kw) -> list[dict]:
    """The first ``per_difficulty`` episodes per difficulty of one scene (generated if missing)."""
    dataset_name = scene_source(dataset_name)  # another renderer's alias: the same episodes
    ensure_episodes(dataset_name, split, per_difficulty, [index], **kw)
    path = episode_path(dataset_name, split, index, kw.get("root"), kw.get("kind", "imagenav"))
    _, episodes = read_episodes(path)
    bins = dataset(dataset_name).difficulties
    by = {d: [e for e in episodes if e["info"]["difficulty"] == d] for d in bins}
    return [e for d in bins for e in by[d][:per_difficulty]]


def eval_episodes(
    dataset_name: str, split: str, per_difficulty: int, difficulties: Iterable[str] = (), **kw
) -> list[dict]:
    """``per_difficulty`` episodes per difficulty over the whole split, scenes round-robin;
    only the bins in ``difficulties`` if given (default: all the dataset's bins).

    Episode ``k`` of a difficulty comes from scene ``k % num_scenes`` (its ``k //
    num_scenes``-th episode there), so a smaller evaluation is a prefix of a larger one.
    """
    dataset_name = scene_source(dataset_name)  # another renderer's alias: the same episodes
    scene_split, _ = resolve_split(dataset_name, split)
    scenes = _scenes(dataset_name, scene_split, kw.get("kind", "imagenav"), kw.get("root"))
    n_scenes = len(scenes)
    need = math.ceil(per_difficulty / n_scenes)
    used = scenes[: min(n_scenes, per_difficulty)]
    ensure_episodes(dataset_name, split, need, used, **kw)
    same = {k: kw[k] for k in ("root", "kind") if k in kw}
    per_scene = {s: load_scene(dataset_name, split, s, need, progress=False, **same) for s in used}
    out = []
    bins = dataset(dataset_name).difficulties
    for difficulty in [d for d in bins if not difficulties or d in difficulties]:
        for k in range(per_difficulty):
            scene = per_scene[scenes[k % n_scenes]]
            out.append([e for e in scene if e["info"]["difficulty"] == difficulty][k // n_scenes])
    return out


def _scenes(dataset_name: str, scene_split: str, kind: str, root: str | None) -> list[int]:
    """The scenes of a split that have episodes of ``kind`` (instance ImageNav: those with
    an eligible goal instance), in index order."""
    if kind == "instance":
        from tasks.instance_episodes import goal_scenes

        return goal_scenes(dataset_name, scene_split, root)
    _kind(kind)  # an unknown kind: the one-line error
    return list(range(dataset(dataset_name).splits[scene_split]))


GOAL_VIEW_TASKS = ("imagenav", "imagenav-pano", "imagenav-nobg")
"""Tasks whose goal image is taken with the agent's camera (HFOV 90 deg, no perturbation):
those whose goals :func:`goal_wall_distance` measures."""


@functools.lru_cache(maxsize=128)
def walls(dataset_name: str, scene_split: str, index: int) -> np.ndarray:
    """The wall segments of a scene (``tasks.geometry.wall_segments``), cached per scene."""
    return wall_segments(generate_house(dataset_name, scene_split, index))


def scene_walls(scene_id: str) -> np.ndarray:
    """:func:`walls` of a scene named by its id (``"rooms/val/003"``, an episode's
    ``scene_id``)."""
    return walls(*parse_scene_id(scene_id))


def goal_wall_distance(dataset_name: str, split: str, episode: dict) -> float:
    """How far the goal camera of an ImageNav ``episode`` of ``dataset/split`` sees before a
    wall (m, ``tasks.geometry.view_wall_distance``); below ~1 m its image is mostly wall."""
    source = scene_source(dataset_name)
    scene_split, _ = resolve_split(source, split)
    index = int(episode["episode_id"].split("-")[0])
    goal = episode["goals"][0]
    x, _, z = goal["position"]
    return view_wall_distance(
        walls(source, scene_split, index), (x, z), quaternion_yaw(goal["rotation"])
    )


def train_episodes(
    dataset_name: str,
    per_scene: int,
    scenes: int | None = None,
    difficulties: Iterable[str] = (),
    min_goal_wall: float = 0.0,
    **kw,
) -> list[dict]:
    """``per_scene`` episodes (a third per difficulty) of the first ``scenes`` training
    scenes (default: all of them); only those of ``difficulties`` if given (a curriculum),
    and, with ``min_goal_wall`` > 0, only those whose goal camera sees at least that far
    before a wall (:func:`goal_wall_distance`: goal images of a blank wall dropped)."""
    dataset_name = scene_source(dataset_name)  # another renderer's alias: the same episodes
    if min_goal_wall > 0 and kw.get("kind", "imagenav") != "imagenav":
        raise UsageError(
            "env.train_goal_min_wall filters ImageNav goal images (the agent's "
            f"camera); not episodes of kind '{kw['kind']}'"
        )
    per = max(1, per_scene // 3)
    n = dataset(dataset_name).splits["train"]
    n = n if scenes is None else min(int(scenes), n)
    keep = set(difficulties) or set(DIFFICULTIES)
    used = [
        s
        for s in _scenes(dataset_name, "train", kw.get("kind", "imagenav"), kw.get("root"))
        if s < n
    ]
    ensure_episodes(dataset_name, "train", per, used, **kw)
    same = {k: kw[k] for k in ("root", "kind") if k in kw}
    out = [
        e
        for s in used
        for e in load_scene(dataset_name, "train", s, per, progress=False, **same)
        if e["info"]["difficulty"] in keep
    ]
    if min_goal_wall > 0:
        out = [e for e in out if goal_wall_distance(dataset_name, "train", e) >= min_goal_wall]
        if not out:
            raise UsageError(
                f"env.train_goal_min_wall={min_goal_wall:g} leaves no training "
                f"episode of {dataset_name}; use a smaller distance"
            )
    return out
