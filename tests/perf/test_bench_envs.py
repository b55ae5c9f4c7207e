"""Env throughput at 128x128: steps/s with 1 and 2 subprocess workers, and reset time.

Run with ``pytest tests/perf/test_bench_envs.py --benchmark-only``; the steps/s are
in ``extra_info`` (and ``benchmark.report.stats``: one round = ``STEPS`` vector steps).
"""

from __future__ import annotations

import numpy as np
import pytest

from tasks import episodes as E
from tasks.imagenav import ImageNavEnv
from tasks.vector import make_vector_env

STEPS = 100


@pytest.fixture(scope="module")
def episodes():
    return E.eval_episodes("houses", "val", 4, progress=False)


@pytest.mark.parametrize("workers", [1, 2])
def test_vector_env_steps_per_second(benchmark, workers, episodes):
    envs = make_vector_env(
        "imagenav", workers, resolution=128, episodes=episodes, max_episode_steps=50
    )
    envs.reset(seed=0)
    rng = np.random.default_rng(0)

    def run():
        for _ in range(STEPS):
            # FORWARD/LEFT/RIGHT only: STOP would make this a reset benchmark.
            envs.step(rng.integers(1, 4, size=workers))

    benchmark.pedantic(run, rounds=3, warmup_rounds=1)
    envs.close()
    rate = STEPS * workers / benchmark.stats.stats.mean
    benchmark.extra_info["env_steps_per_s"] = rate
    print(f"\n{workers} worker(s): {rate:.0f} env steps/s at 128x128")
    assert rate > 5


def test_reset_time(benchmark, episodes):
    env = ImageNavEnv("houses", "val", 128, episodes=episodes)
    env.reset(seed=0, options={"episode_index": 0})
    counter = iter(range(10**6))

    def reset():
        # Cycles over episodes of several scenes, so the mean includes scene switches.
        env.reset(seed=0, options={"episode_index": next(counter) % len(episodes)})

    benchmark.pedantic(reset, rounds=12, warmup_rounds=0)
    env.close()
    print(f"\nreset: {benchmark.stats.stats.mean * 1e3:.0f} ms mean")


@pytest.mark.parametrize("resolution", [64, 128])
@pytest.mark.parametrize("dataset", ["houses", "houses-pybullet"])
def test_renderer_frames_per_second(benchmark, dataset, resolution, episodes):
    """Frames/s of one renderer alone (MiniWorld, or pybullet's TinyRenderer for
    houses-pybullet/val): the agent view of one pose turned 30 deg per frame."""
    from tasks.renderers import make_renderer

    world = make_renderer(dataset, resolution)
    ep = episodes[0]
    from tasks.house_specs import parse_scene_id
    from tasks.houses import generate_house

    world.load(generate_house(*parse_scene_id(ep["scene_id"])), ep["start_position"][::2], 0.0)
    world.render_view()

    def run():
        for k in range(STEPS):
            world.render_view(None, k * np.pi / 6)

    benchmark.pedantic(run, rounds=3, warmup_rounds=0)
    world.close()
    rate = STEPS / benchmark.stats.stats.mean
    benchmark.extra_info["frames_per_s"] = rate
    print(f"\n{dataset} at {resolution}x{resolution}: {rate:.0f} frames/s")
    assert rate > 1


def test_bench_occupancy_grid_and_field(benchmark):
    """A generated house's occupancy grid plus one geodesic field (docs/reference.md §8
    measured ~3 s a scene before the grid was vectorised)."""
    from tasks.geometry import OccupancyGrid
    from tasks.houses import generate_house

    house = generate_house("houses", "val", 4)

    def run():
        grid = OccupancyGrid.build(house)
        return grid.field(tuple(grid.navigable_points()[0]))

    field = benchmark.pedantic(run, rounds=3, warmup_rounds=0)
    assert np.isfinite(field).any()
