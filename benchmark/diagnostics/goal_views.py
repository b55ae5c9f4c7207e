"""How often a goal image shows little but a wall, and how recorded runs do on those goals.

An ImageNav goal is a view from the goal position at a random heading
(``tasks/episodes.py``), so some goal images face a wall from close by and show nothing
else: a bare wall carries little information about where it was taken. A goal's **wall
distance** here is the farthest of three horizontal rays from the goal camera, along its
view axis and +-0.4 rad (the central 46 deg of the 90-deg view), to MiniWorld's
collision walls (``tasks.geometry.ray_wall_distance``; a ray through a doorway goes on
into the next room; objects and pictures are not walls). A goal is **near a wall** when
that distance is below ``near`` (1 m by default): the wall then fills the middle of the
image.

:func:`report` joins this with the episodes of recorded runs and evaluation records: per
run, split and control, the share of near-wall goals and the success rate on each side.
It is a measurement of the episodes as they are; no split is filtered.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from benchmark.core.errors import UsageError
from tasks.episodes import GOAL_VIEW_TASKS as TASKS


def wall_distance(dataset_name: str, split: str, episode: dict) -> float:
    """The goal camera's wall distance (m) of an ImageNav ``episode`` of ``dataset/split``."""
    from tasks import episodes as E

    return E.goal_wall_distance(dataset_name, split, episode)


def split_distances(dataset_name: str, split: str, per: int, difficulties=()) -> pd.DataFrame:
    """``episode_id`` -> ``wall_distance`` for the evaluation episodes of a split, as the
    evaluator draws them (``tasks.episodes.eval_episodes``)."""
    from tasks import episodes as E

    episodes = E.eval_episodes(dataset_name, split, per, difficulties)
    rows = [
        {"episode_id": e["episode_id"], "wall_distance": wall_distance(dataset_name, split, e)}
        for e in episodes
    ]
    return pd.DataFrame(rows)


def record_frame(path: Path) -> pd.DataFrame:
    """A run's or evaluation record's episodes with each goal's wall distance."""
    episodes, config = path / "episodes.parquet", path / "config.json"
    if not episodes.exists() or not config.exists():
        raise UsageError(
            f"{path} is not a finished run or evaluation record (no episodes.parquet/config.json)"
        )
    cfg = json.loads(config.read_text())
    if cfg["task"] not in TASKS:
        raise UsageError(
            f"{path.name}: goal views are measured on the tasks whose goal "
            f"camera is the agent's (90-deg HFOV): {', '.join(TASKS)}; not "
            f"'{cfg['task']}'"
        )
    df = pd.read_parquet(episodes)
    df["control"] = df["control"].fillna("")
    per = int(cfg["eval"]["episodes_per_difficulty"])
    diffs = tuple(cfg["eval"]["difficulties"])
    parts = []
    for (ds, split), part in df.groupby(["dataset", "split"], sort=True):
        dist = split_distances(ds, split, per, diffs)
        parts.append(part.merge(dist, on="episode_id", how="left", validate="many_to_one"))
    out = pd.concat(parts, ignore_index=True)
    if out["wall_distance"].isna().any():
        missing = out.loc[out["wall_distance"].isna(), "episode_id"].iloc[0]
        raise UsageError(
            f"{path.name}: episode {missing} is not in the evaluation plan its "
            "config gives (episodes from another version?)"
        )
    out.insert(0, "record", path.name)
    return out


def report(paths: list[Path], near: float = 1.0) -> pd.DataFrame:
    """Per record, split and control: episodes, the share of near-wall goals, and the
    success rate (%) on near-wall goals and on the others."""
    rows = []
    for path in paths:
        df = record_frame(path)
        for (rec, ds, split, control), g in df.groupby(["record", "dataset", "split", "control"]):
            is_near = g["wall_distance"] < near
            rows.append(
                {
                    "record": rec,
                    "split": f"{ds}/{split}",
                    "control": control or "-",
                    "episodes": len(g),
                    "near_wall_share": round(100 * float(is_near.mean()), 1),
                    "sr_near_wall": _pct(g.loc[is_near, "success"]),
                    "sr_other": _pct(g.loc[~is_near, "success"]),
                    "median_wall_distance": round(float(g["wall_distance"].median()), 2),
                }
            )
    return pd.DataFrame(rows)


def _pct(values: pd.Series) -> float:
    return round(100 * float(values.mean()), 1) if len(values) else math.nan
