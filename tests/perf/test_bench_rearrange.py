"""CPU benchmarks of the rearrangement task (pytest-benchmark): decisions/s, physics steps/s.

Run with ``pytest tests/perf/test_bench_rearrange.py --benchmark-only -p no:cacheprovider
< /dev/null`` (stdin closed: ManiSkill must never wait on an asset prompt). One env at the
paper's 128x128, built once; its build time (including the first render, which compiles
lavapipe's shaders) is recorded in ``extra_info``. Decisions are oracle decisions, so about
half pick and half place, each with one render; *done* is not timed.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

# ManiSkill 3.0.1 calls np.isnan on a torch action every control step (numpy 2 deprecation).
pytestmark = pytest.mark.filterwarnings("ignore:__array_wrap__:DeprecationWarning")


@pytest.fixture(scope="module")
def bench_env():
    from tasks.rearrange import RearrangeEnv

    start = time.perf_counter()
    env = RearrangeEnv(resolution=128)
    env.reset(seed=0, options={"episode_index": 0, "split": "val"})
    env.build_seconds = time.perf_counter() - start
    yield env
    env.close()


def test_bench_rearrange_oracle_decisions(benchmark, bench_env):
    env, counter = bench_env, {"episodes": 0}

    def setup():
        env.reset(seed=0, options={"episode_index": counter["episodes"], "split": "val"})
        counter["episodes"] += 1
        return (), {}

    def decide_until_done():
        decisions = 0
        while (action := env.oracle_action()) != env.done_action:
            env.step(action)
            decisions += 1
        return decisions, env.physics_steps

    decisions, physics = benchmark.pedantic(decide_until_done, setup=setup, rounds=3)
    per_episode = benchmark.stats.stats.mean
    benchmark.extra_info.update(
        build_seconds=round(env.build_seconds, 2),
        decisions_per_s=round(decisions / per_episode, 2),
        physics_steps_per_decision=physics / max(decisions, 1),
    )


def test_bench_rearrange_physics_steps(benchmark, bench_env):
    """Raw PhysX steps of the whole scene (arm, 5 objects, parked pool, table)."""
    env = bench_env
    env.reset(seed=0, options={"episode_index": 1, "split": "val"})
    steps = 100

    def physics():
        for _ in range(steps):
            env.ms.scene.step()

    benchmark.pedantic(physics, rounds=3)
    benchmark.extra_info["physics_steps_per_s"] = round(steps / benchmark.stats.stats.mean, 1)


def test_bench_rearrange_control_steps(benchmark, bench_env):
    """Control steps as the scripted controller takes them: IK + 10 physics steps each."""
    env = bench_env
    env.reset(seed=0, options={"episode_index": 2, "split": "val"})
    hold, steps = np.asarray(env.ms.home_tcp), 20

    def control():
        for _ in range(steps):
            env.controller.move_to(hold)  # converged already: one IK + PD step each

    benchmark.pedantic(control, rounds=3)
    per_control = env.ms.sim_freq // env.ms.control_freq
    rate = steps / benchmark.stats.stats.mean
    benchmark.extra_info.update(
        control_steps_per_s=round(rate, 1), physics_steps_per_s=round(rate * per_control, 1)
    )


def test_bench_rearrange_render(benchmark, bench_env):
    """One 128x128 RGB render of the fixed camera (lavapipe on CPU here)."""
    benchmark.pedantic(bench_env.ms.render_rgb, rounds=5)
    benchmark.extra_info["renders_per_s"] = round(1 / benchmark.stats.stats.mean, 1)
