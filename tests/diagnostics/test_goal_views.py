"""Goal views facing a wall: the ray cast against MiniWorld's walls and the report."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from benchmark.core.errors import UsageError


def test_ray_wall_distance_in_a_room_with_a_doorway():
    from tasks.geometry import ray_wall_distance

    # a 2 x 2 m room; its east wall (x = 2) has a doorway for z in (0.8, 1.2)
    segs = np.array(
        [
            [(0, 0), (2, 0)],
            [(0, 2), (2, 2)],
            [(0, 0), (0, 2)],
            [(2, 0), (2, 0.8)],
            [(2, 1.2), (2, 2)],
        ],
        dtype=float,
    )
    assert ray_wall_distance(segs, (0.5, 1.5), 0.0) == pytest.approx(1.5)  # +x, below the door
    assert ray_wall_distance(segs, (0.5, 1.5), math.pi) == pytest.approx(0.5)  # -x
    # MiniWorld's heading pi/2 looks along -z (dir_vec = (cos, 0, -sin))
    assert ray_wall_distance(segs, (0.5, 1.5), math.pi / 2) == pytest.approx(1.5)
    assert ray_wall_distance(segs, (0.5, 1.0), 0.0) == math.inf  # out through the doorway
    diag = ray_wall_distance(segs, (1.0, 1.0), -math.pi / 4)  # towards (2, 2): the corner
    assert diag == pytest.approx(math.sqrt(2))


def test_wall_distance_of_generated_goals_matches_the_house():
    """In a generated scene, the goal nearest the west wall sees it within a step when it
    faces west and sees farther when it faces east."""
    from benchmark.diagnostics.goal_views import wall_distance
    from tasks import episodes as E

    eps = E.eval_episodes("rooms", "val", 7, ("easy",))
    ep = min(eps, key=lambda e: e["goals"][0]["position"][0])  # the most western goal
    west, east = (
        dict(ep, goals=[dict(ep["goals"][0], rotation=E.yaw_quaternion(y))]) for y in (math.pi, 0.0)
    )
    assert wall_distance("rooms", "val", west) < wall_distance("rooms", "val", east)


def test_training_filter_drops_exactly_the_goals_facing_a_wall():
    """``env.train_goal_min_wall`` keeps the training episodes whose goal sees at least
    that far, and only those; at its default (0) it changes neither the pool nor the
    demos' name, so recorded demos stay valid."""
    from baselines.trainers.common import demo_key
    from benchmark.core import config as C
    from tasks import episodes as E

    every = E.train_episodes("rooms", 30, scenes=3, difficulties=("easy",))
    kept = E.train_episodes("rooms", 30, scenes=3, difficulties=("easy",), min_goal_wall=1.0)
    dist = {e["episode_id"]: E.goal_wall_distance("rooms", "train", e) for e in every}
    assert [e["episode_id"] for e in kept] == [i for i, d in dist.items() if d >= 1.0]
    assert 0 < len(kept) < len(every)
    with pytest.raises(UsageError, match="train_goal_min_wall"):
        E.train_episodes("houses", 30, scenes=1, min_goal_wall=1.0, kind="instance")
    with pytest.raises(UsageError, match="leaves no training episode of rooms"):
        E.train_episodes("rooms", 30, scenes=3, difficulties=("easy",), min_goal_wall=1e3)
    cfg = C.RunConfig(task="imagenav", agent="ef")
    key = demo_key(cfg)
    assert demo_key(C.apply_overrides(cfg, {"env.train_goal_min_wall": 0.0})) == key
    assert demo_key(C.apply_overrides(cfg, {"env.train_goal_min_wall": 1.0})) != key


def test_report_splits_success_by_wall_distance(tmp_path, monkeypatch):
    from benchmark.diagnostics import goal_views

    rec = tmp_path / "imagenav__ef__dagger__mini__seed0"
    rec.mkdir()
    cfg = {"task": "imagenav", "eval": {"episodes_per_difficulty": 2, "difficulties": ["easy"]}}
    (rec / "config.json").write_text(json.dumps(cfg))
    pd.DataFrame(
        {
            "dataset": ["rooms"] * 4,
            "split": ["val"] * 4,
            "episode_id": ["a", "b", "a", "b"],
            "control": [None, None, "shuffled-goal", "shuffled-goal"],
            "success": [1.0, 0.0, 0.0, 0.0],
        }
    ).to_parquet(rec / "episodes.parquet")
    monkeypatch.setattr(
        goal_views,
        "split_distances",
        lambda *a, **k: pd.DataFrame({"episode_id": ["a", "b"], "wall_distance": [3.0, 0.4]}),
    )
    table = goal_views.report([rec], near=1.0)
    own = table[table.control == "-"].iloc[0]
    assert (own.episodes, own.near_wall_share, own.sr_near_wall, own.sr_other) == (
        2,
        50.0,
        0.0,
        100.0,
    )
    assert table[table.control == "shuffled-goal"].iloc[0].sr_other == 0.0
    with pytest.raises(UsageError, match="not a finished run"):
        goal_views.record_frame(tmp_path / "missing")
