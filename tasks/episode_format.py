"""The episode file format and what every episode sampler shares: difficulty bins, goal
groups, yaw quaternions, split resolution, start picking and the ``json.gz`` files.

The samplers live in ``tasks/episodes.py`` (ImageNav) and ``tasks/instance_episodes.py``
(instance ImageNav); both build on this module, which imports neither.
"""

from __future__ import annotations

import gzip
import json
import math
import os
from pathlib import Path

import numpy as np

from benchmark.core.atomic import atomic_write_bytes
from benchmark.core.errors import UnknownNameError, UsageError
from tasks.houses import GENERATOR_VERSION, data_dir, dataset

DIFFICULTIES = {"easy": (1.5, 3.0), "medium": (3.0, 5.0), "hard": (5.0, 10.0)}
GROUP = 10
"""Episodes that share one goal position (and so one Dijkstra)."""
RATIO_THRESHOLD = 1.1
SUCCESS_RADIUS = 1.0
REQUIRED_KEYS = ("episode_id", "scene_id", "start_position", "start_rotation", "goals", "info")

KINDS = {"imagenav": ("episodes", 1), "instance": ("instance-episodes", 2)}
"""Episode kinds: (folder under the data directory, format version). ImageNav's sampler is
``tasks/episodes.py``, instance ImageNav's ``tasks/instance_episodes.py``."""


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


def pick_starts(g, field_vals, pts, goal, lo, hi, sampler, count):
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


def xyz(p) -> list[float]:
    """[x, 0, z] (habitat's 3D layout, floor at y = 0) from an (x, z) point."""
    return [round(float(p[0]), 4), 0.0, round(float(p[1]), 4)]


def episode_path(
    dataset_name: str, split: str, index: int, root: str | None = None, kind: str = "imagenav"
) -> str:
    if kind not in KINDS:
        raise UnknownNameError("episode kind", kind, tuple(KINDS))
    name, version = KINDS[kind]
    folder = os.path.join(root or data_dir(), name, f"v{GENERATOR_VERSION}.{version}")
    return os.path.join(folder, dataset_name, split, f"{index:03d}.json.gz")


def write_episodes(path: str, episodes: list[dict], per_difficulty: int) -> None:
    """Write atomically (a temporary file, then rename; a failed write leaves no temporary
    file, and its error names ``path``)."""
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
