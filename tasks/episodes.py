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
import gzip
import json
import math
import multiprocessing as mp
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from benchmark.core.errors import UnknownNameError, UsageError
from benchmark.core.seeding import rng
from tasks.geometry import OccupancyGrid, view_wall_distance, wall_segments
from tasks.houses import (
    GENERATOR_VERSION,
    data_dir,
    dataset,
    generate_house,
    scene_id,
    scene_source,
)

VERSION = 1
"""Episode format/sampler version (with the house generator's version in the path)."""
DIFFICULTIES = {"easy": (1.5, 3.0), "medium": (3.0, 5.0), "hard": (5.0, 10.0)}
GROUP = 10
"""Episodes that share one goal position (and so one Dijkstra)."""
RATIO_THRESHOLD = 1.1
SUCCESS_RADIUS = 1.0
REQUIRED_KEYS = ("episode_id", "scene_id", "start_position", "start_rotation", "goals", "info")


def resolve_split(dataset_name: str, split: str) -> tuple[str, str]:
    """Episode split -> (scene split, sampler); ``val-b`` is the val scenes, sampler b."""
    spec = dataset(dataset_name)
    valid = [*spec.splits, *(f"{s}-b" for s in spec.splits if s != "train")]
    if split not in valid:
        raise UnknownNameError("split", split, valid, where=f"of dataset '{dataset_name}'")
    return (split[:-2], "b") if split.endswith("-b") else (split, "a")


def yaw_quaternion(yaw: float) -> list[float]:
    """[x, y, z, w] of a rotation by ``yaw`` radians about +y."""
    return [0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2)]


def quaternion_yaw(q) -> float:
    """Inverse of :func:`yaw_quaternion`."""
    return 2.0 * math.atan2(q[1], q[3])


def _pick_starts(g, field_vals, pts, goal, lo, hi, sampler, count):
    """Indices into ``pts`` of ``count`` starts in [lo, hi], or None if too few fit;
    ``goal`` is a point (x, z) or ``(K, 2)`` points (the Euclidean distance is to the
    nearest: instance ImageNav's view points)."""
    cand = np.nonzero((field_vals >= lo) & (field_vals <= hi))[0]
    if len(cand) < count:
        return None
    goals = np.asarray(goal, dtype=np.float64).reshape(-1, 2)
    euclid = np.hypot(pts[cand, 0, None] - goals[:, 0], pts[cand, 1, None] - goals[:, 1]).min(1)
    ratio = field_vals[cand] / np.maximum(euclid, 1e-6)
    if sampler == "a":
        # Weighted choice == habitat's accept/reject with these accept probabilities.
        weight = np.where(ratio < RATIO_THRESHOLD, 20 * (ratio - 0.98) ** 2, 1.0)
        if np.count_nonzero(weight > 1e-9) < count:
            return None
        chosen = g.choice(cand, size=count, replace=False, p=weight / weight.sum())
        return [int(c) for c in chosen]
    straight, curved = cand[ratio < RATIO_THRESHOLD], cand[ratio >= RATIO_THRESHOLD]
    need_s, need_c = (count + 1) // 2, count // 2
    if len(straight) < need_s or len(curved) < need_c:
        return None
    s = g.choice(straight, size=need_s, replace=False)
    c = g.choice(curved, size=need_c, replace=False)
    return [int(v) for pair in zip(s, [*c, None], strict=False) for v in pair if v is not None]


def _xyz(p) -> list[float]:
    """[x, 0, z] (habitat's 3D layout, floor at y = 0) from an (x, z) point."""
    return [round(float(p[0]), 4), 0.0, round(float(p[1]), 4)]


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
                starts = _pick_starts(g, vals, pts, goal, lo, hi, sampler, GROUP)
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
                        "start_position": _xyz(pts[s]),
                        "start_rotation": yaw_quaternion(float(yaws[k, 0])),
                        "goals": [
                            {
                                "position": _xyz(goal),
                                "rotation": yaw_quaternion(float(yaws[k, 1])),
                                "radius": SUCCESS_RADIUS,
                            }
                        ],
                        "info": info,
                    }
                )
    return out


KINDS = ("imagenav", "instance")
"""Episode kinds: ImageNav (this module) and instance ImageNav (``tasks/instance_episodes``)."""


def _kind(kind: str):
    """(generator, folder name, format version) of an episode kind."""
    if kind == "imagenav":
        return scene_episodes, "episodes", VERSION
    if kind == "instance":
        from tasks import instance_episodes as IE  # renders (coverage checks): lazy

        return IE.scene_episodes, "instance-episodes", IE.VERSION
    raise UnknownNameError("episode kind", kind, KINDS)


def episode_path(
    dataset_name: str, split: str, index: int, root: str | None = None, kind: str = "imagenav"
) -> str:
    _, name, version = _kind(kind)
    folder = os.path.join(root or data_dir(), name, f"v{GENERATOR_VERSION}.{version}")
    return os.path.join(folder, dataset_name, split, f"{index:03d}.json.gz")


def write_episodes(path: str, episodes: list[dict], per_difficulty: int) -> None:
    """Write atomically (a temporary file, then rename; a failed write leaves no temporary
    file, and its error names ``path``)."""
    from benchmark.core.runs import atomic_write_bytes

    text = json.dumps({"per_difficulty": per_difficulty, "episodes": episodes})
    atomic_write_bytes(Path(path), gzip.compress(text.encode("utf-8"), mtime=0))


def read_episodes(path: str) -> tuple[int, list[dict]]:
    """(per_difficulty, episodes) of a file; a corrupt file raises a :class:`UsageError`."""
    hint = "delete it to have it regenerated, or run 'python -m benchmark episodes'"
    try:
        with gzip.open(path, "rt", encoding="utf-8") as f:
            data = json.load(f)
        per, episodes = int(data["per_difficulty"]), data["episodes"]
        for ep in episodes:
            missing = [k for k in REQUIRED_KEYS if k not in ep]
            if missing:
                raise KeyError(", ".join(missing))
            if ep["info"].get("difficulty") not in DIFFICULTIES or not ep["goals"]:
                raise ValueError(f"episode {ep.get('episode_id')}: bad difficulty or goals")
    except (OSError, EOFError, ValueError, KeyError, TypeError) as err:
        raise UsageError(
            f"corrupt episode file {path} ({type(err).__name__}: {err}); {hint}"
        ) from None
    return per, episodes


def _generate_one(job: tuple[str, str, int, int, str, str]) -> int:
    dataset_name, split, index, per, root, kind = job
    generate = _kind(kind)[0]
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
def _walls(dataset_name: str, scene_split: str, index: int) -> np.ndarray:
    return wall_segments(generate_house(dataset_name, scene_split, index))


def goal_wall_distance(dataset_name: str, split: str, episode: dict) -> float:
    """How far the goal camera of an ImageNav ``episode`` of ``dataset/split`` sees before a
    wall (m, ``tasks.geometry.view_wall_distance``); below ~1 m its image is mostly wall."""
    source = scene_source(dataset_name)
    scene_split, _ = resolve_split(source, split)
    index = int(episode["episode_id"].split("-")[0])
    goal = episode["goals"][0]
    x, _, z = goal["position"]
    return view_wall_distance(
        _walls(source, scene_split, index), (x, z), quaternion_yaw(goal["rotation"])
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
