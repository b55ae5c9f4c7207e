"""Soaks (benchmark/diagnostics/soak.py): random actions for many steps, invariants at
every step."""

from __future__ import annotations

import math

import pytest

from benchmark.diagnostics import soak as S


def test_a_short_soak_keeps_every_invariant():
    res = S.soak("imagenav", "rooms", "val", 800, progress=False)
    assert res.steps == 800 and res.episodes >= 1 and res.rate > 0
    assert res.violations == []
    assert res.rss_start_mb > 0 and res.rss_end_mb > 0
    row = res.row()
    assert set(row) >= {"steps_per_s", "rss_growth_mb", "violations", "off_component_steps"}


def test_metric_ranges_are_checked_by_kind():
    from tasks.imagenav import ImageNavEnv

    good = {
        "success": 1.0,
        "spl": 0.5,
        "soft_spl": 0.5,
        "distance_to_goal": 0.3,
        "angle_to_goal": 0.1,
        "angle_success": 1.0,
        "num_steps": 9,
        "collisions": 0,
        "return": 9.0,
        "path_length": 2.0,
    }
    assert S.metric_problems(ImageNavEnv, good, cap=500) == []
    bad = {**good, "spl": 1.5, "collisions": -1, "return": math.nan, "num_steps": 501}
    assert S.metric_problems(ImageNavEnv, bad, cap=500) == [
        "spl=1.5 outside [0, 1]",
        "collisions=-1 < 0",
        "return=nan",
        "num_steps=501 > cap 500",
    ]


def test_reward_stays_finite_off_the_navigable_component(monkeypatch):
    """The soak found agents that slip through diagonal gaps into free cells that the
    geodesic field does not reach: there the distance is inf and the ZER shaping term was
    inf - inf = nan. Now such a step earns the slack reward only."""
    from tasks.imagenav import FORWARD, SLACK, ImageNavEnv

    env = ImageNavEnv("rooms", "val", 64, per_difficulty=1)
    env.reset(seed=0, options={"episode_index": 0})
    monkeypatch.setattr(env, "geodesic_distance", lambda point, snap=0.0: math.inf)
    _, reward, *_ = env.step(FORWARD)
    assert reward == pytest.approx(SLACK)
    monkeypatch.undo()
    _, reward, *_ = env.step(FORWARD)
    assert math.isfinite(reward)
    env.close()


def test_a_pocket_off_the_navigable_component_snaps_to_the_field():
    """Free cells joined to the rest only diagonally are not in the navigable component:
    their field is inf; the agent's own distance snaps to the nearest reachable cells."""
    import numpy as np

    from tasks.geometry import OccupancyGrid

    free = np.zeros((10, 10), dtype=bool)
    free[:5, :5] = True  # the navigable component
    free[5, 5] = free[6:, 6:] = True  # a pocket, joined to it only at a corner
    grid = OccupancyGrid(free, 0.0, 0.0, 0.1, 0.05)
    assert not grid.navigable[7, 7] and grid.navigable[4, 4]
    field = grid.field((0.05, 0.05))
    pocket = (0.75, 0.75)
    assert grid.distance(field, pocket) == math.inf
    snapped = grid.distance(field, pocket, snap=1.0)
    corner = float(field[4, 4]) + math.hypot(0.75 - 0.45, 0.75 - 0.45)
    assert snapped == pytest.approx(corner, abs=1e-6)
    assert grid.distance(field, pocket, snap=0.2) == math.inf  # nothing within 0.2 m
    assert grid.distance(field, (0.25, 0.25), snap=1.0) == grid.distance(field, (0.25, 0.25))


@pytest.mark.slow
@pytest.mark.parametrize("row", S.MATRIX, ids=[f"{t}-{d}" for t, d, _ in S.MATRIX])
def test_soak_every_task_and_dataset(row):
    task, dataset, split = row
    res = S.soak(task, dataset, split, 200 if task == "rearrange" else 20_000, progress=False)
    assert res.violations == [], res.violations[:5]
