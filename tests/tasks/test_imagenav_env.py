"""The ImageNav envs: gymnasium API, determinism, ZER reward and habitat measures.

All tests share one env per class (building an OpenGL context takes seconds) on two
episodes per difficulty of houses/val at 32x32.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tasks  # noqa: F401 - registers the gymnasium ids
from baselines.reference import OracleAgent
from benchmark.core.errors import UnknownNameError, UsageError
from tasks import episodes as E
from tasks.imagenav import (
    FORWARD,
    LEFT,
    RIGHT,
    STOP,
    ImageNavEnv,
)
from tasks.imagenav_variants import ImageNavPanoEnv, ImageNavPerturbedEnv
from tasks.nav_metrics import soft_spl, spl

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out

RES = 32


@pytest.fixture(scope="module")
def episodes():
    return E.eval_episodes("houses", "val", 2, progress=False)


@pytest.fixture(scope="module")
def env(episodes):
    e = ImageNavEnv("houses", "val", RES, episodes=episodes)
    yield e
    e.close()


@pytest.mark.parametrize(
    "gym_id", ["fgbench/ImageNav-v0", "fgbench/ImageNavPano-v0", "fgbench/ImageNavPerturbed-v0"]
)
def test_check_env_every_task(gym_id, episodes):
    e = gymnasium.make(gym_id, resolution=RES, episodes=episodes[:2], disable_env_checker=True)
    check_env(e.unwrapped, skip_render_check=True)
    obs, _ = e.reset(seed=0)
    views = 4 if "Pano" in gym_id else 1
    assert obs["rgb"].shape == ((RES, RES, 3) if views == 1 else (4, RES, RES, 3))
    assert obs["imagegoal"].shape == (RES, RES, 3) and obs["rgb"].dtype == np.uint8
    e.close()


def _rollout(env, actions, index=0, seed=0):
    obs, info = env.reset(seed=seed, options={"episode_index": index})
    out = [(obs, 0.0, info)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, info))
        if term or trunc:
            break
    return out


def test_same_seed_same_observations_and_rewards(env):
    acts = [FORWARD, LEFT, FORWARD, FORWARD, 3, FORWARD]
    a, b = _rollout(env, acts, index=3), _rollout(env, acts, index=3)
    for (oa, ra, _), (ob, rb, _) in zip(a, b, strict=True):
        assert np.array_equal(oa["rgb"], ob["rgb"]) and ra == rb
    first, _ = env.reset(seed=7)
    again, _ = env.reset(seed=7)
    assert np.array_equal(first["imagegoal"], again["imagegoal"])


def test_immediate_stop_by_hand(env):
    out = _rollout(env, [STOP])
    _, reward, info = out[-1]
    assert reward == pytest.approx(-0.01)  # slack only; D unchanged; too far to succeed
    assert info["success"] == 0 and info["spl"] == 0 and info["soft_spl"] == 0
    assert info["num_steps"] == 1 and info["collisions"] == 0


def test_turns_and_moves_reward_by_hand(env):
    out = _rollout(env, [LEFT, FORWARD])
    (_, _, i0), (_, r1, i1), (_, r2, i2) = out
    far = i0["distance_to_goal"] > 1.0
    assert far and r1 == pytest.approx(-0.01)  # turning far from the goal: D = geo + pi
    assert r2 == pytest.approx(-0.01 + i1["distance_to_goal"] - i2["distance_to_goal"], abs=1e-9)


def test_oracle_succeeds_without_collisions_and_reward_matches_zer(env):
    agent = OracleAgent()
    for index in (0, 2, 4):
        obs, info = env.reset(seed=index, options={"episode_index": index})
        agent.reset(env, index)
        rewards, done = [], False
        while not done:
            obs, r, term, trunc, info = env.step(agent.act(obs, info))
            rewards.append(r)
            done = term or trunc
        assert info["success"] == 1 and info["collisions"] == 0 and info["angle_success"] == 1
        assert rewards[-1] == pytest.approx(-0.01 + 10.0)  # STOP: D unchanged + full bonus
        d0 = info["geodesic_start"]
        assert info["spl"] == pytest.approx(d0 / max(d0, info["path_length"]))
        assert info["path_length"] == pytest.approx(0.25 * round(info["path_length"] / 0.25))


def test_fixed_turn_oracle_solves_its_episodes_turning_right_only_at_what_it_sees(env):
    """``il.expert=fixed-turn``: the same goals reached without a collision, and a RIGHT
    only towards a heading in view: at most one before each move (the best heading is then
    ahead), and at most one more to face the goal view, so never 3 in a row, while the
    geodesic oracle turns the short way, up to 6 RIGHTs in a row."""
    agent = OracleAgent(search="left")
    for index in range(6):
        obs, info = env.reset(seed=index, options={"episode_index": index})
        agent.reset(env, index)
        actions, done = [], False
        while not done:
            actions.append(agent.act(obs, info))
            obs, _, term, trunc, info = env.step(actions[-1])
            done = term or trunc
        assert info["success"] == 1 and info["collisions"] == 0, index
        runs = "".join("R" if a == RIGHT else "." for a in actions).split(".")
        assert max(map(len, runs)) <= 2, (index, actions)
    with pytest.raises(ValueError, match="valid: shortest, left"):
        OracleAgent(search="right")


def test_metric_functions_by_hand():
    assert spl(True, 4.0, 5.0) == pytest.approx(0.8) and spl(False, 4.0, 5.0) == 0
    assert spl(True, 4.0, 3.0) == 1.0
    assert soft_spl(1.0, 4.0, 5.0) == pytest.approx(0.75 * 0.8)
    assert soft_spl(5.0, 4.0, 2.0) == 0.0


def test_grid_free_cells_agree_with_miniworld_collision(env):
    env.reset(seed=0, options={"episode_index": 0})
    grid, rng = env._grid, np.random.default_rng(0)
    rows, cols = np.nonzero(grid.free)
    for k in rng.choice(len(rows), 300, replace=False):
        assert env.is_free(grid.center(rows[k], cols[k]))
    inside_blocked = np.nonzero(~grid.free)
    picks = rng.choice(len(inside_blocked[0]), 300, replace=False)
    house = env._world._spec
    for k in picks:
        p = grid.center(inside_blocked[0][k], inside_blocked[1][k])
        if any(r.min_x < p[0] < r.max_x and r.min_z < p[1] < r.max_z for r in house.rooms):
            assert not env.is_free(p)


def test_batched_free_test_is_miniworlds_own(env):
    """``free_points`` (the oracle's 12 headings at once) gives MiniWorld's per-point
    collision answer for every point, walls, furniture and the space outside included."""
    env.reset(seed=0, options={"episode_index": 0})
    w, gen = env._world, np.random.default_rng(1)
    pts = np.column_stack(
        [
            gen.uniform(w.min_x - 0.5, w.max_x + 0.5, 3000),
            gen.uniform(w.min_z - 0.5, w.max_z + 0.5, 3000),
        ]
    )
    one = np.array([env.is_free(p) for p in pts])
    assert np.array_equal(env.free_points(pts), one)
    assert 0.2 < one.mean() < 0.9  # both answers are common


def test_perturbed_goal_cameras_within_ranges(episodes):
    e = ImageNavPerturbedEnv("houses", "val", RES, episodes=episodes)
    cams = [e.goal_camera(ep) for ep in episodes]
    assert all(
        0.8 <= c["height"] <= 1.5 and -5 <= c["pitch"] <= 5 and 60 <= c["hfov"] <= 120 for c in cams
    )
    assert len({round(c["hfov"], 6) for c in cams}) == len(cams)
    assert cams == [e.goal_camera(ep) for ep in episodes]


def test_pano_front_view_equals_single_camera(env, episodes):
    pano = ImageNavPanoEnv("houses", "val", RES, episodes=episodes)
    p_obs, _ = pano.reset(seed=0, options={"episode_index": 1})
    s_obs, _ = env.reset(seed=0, options={"episode_index": 1})
    assert np.array_equal(p_obs["rgb"][0], s_obs["rgb"])
    assert np.array_equal(p_obs["imagegoal"], s_obs["imagegoal"])
    pano.close()


def test_bad_input_errors(env):
    env.reset(seed=0, options={"episode_index": 0})
    for bad in (4, -1, 1.5, "x"):
        with pytest.raises(UsageError, match="invalid action"):
            env.step(bad)
    with pytest.raises(UsageError, match="out of range"):
        env.reset(options={"episode_index": 10**6})
    with pytest.raises(UnknownNameError, match="dataset"):
        ImageNavEnv(dataset="gibson")
    with pytest.raises(UnknownNameError, match="split"):
        ImageNavEnv(split="test")


def test_mesh_radius_table_matches_miniworld(env):
    env.reset(seed=0, options={"episode_index": 0})
    from miniworld.entity import MeshEnt

    from tasks.house_specs import MESH_RADIUS_PER_HEIGHT

    for name, ratio in MESH_RADIUS_PER_HEIGHT.items():
        assert MeshEnt(name, 1.0).radius == pytest.approx(ratio, abs=1e-5)
    assert math.isfinite(env.geodesic_distance(env.agent_pose()[:2]))


def test_training_curriculum_and_scene_grouping():
    kwargs = dict(episodes_per_scene=6, train_scenes=3, train_difficulties=("easy",))
    e = ImageNavEnv("houses", "train", RES, scene_repeat_episodes=3, **kwargs)
    try:
        assert {ep["info"]["difficulty"] for ep in e.episodes} == {"easy"}
        assert len(e.episodes) == 3 * 2  # 6 per scene = 2 per bin, only the easy ones kept
        runs = [e.reset(seed=s)[1] for s in range(9)]
        assert {r["difficulty"] for r in runs} == {"easy"}
        scenes = [r["scene_id"] for r in runs]
        assert all(len(set(scenes[i : i + 3])) == 1 for i in (0, 3, 6))  # 3 in a row
        # a fresh env with the same seeds draws the same episodes
        again = ImageNavEnv("houses", "train", RES, scene_repeat_episodes=3, **kwargs)
        assert [again.reset(seed=s)[1]["episode_id"] for s in range(9)] == [
            r["episode_id"] for r in runs
        ]
        again.close()
        # mid-block, restart_episodes makes the env draw as a fresh one (PPO's exact resume)
        e.reset(seed=11)
        e.restart_episodes()
        assert [e.reset(seed=s)[1]["episode_id"] for s in range(9)] == [
            r["episode_id"] for r in runs
        ]
    finally:
        e.close()
    with pytest.raises(UnknownNameError, match="unknown bin 'eazy'"):
        ImageNavEnv("houses", "train", RES, train_difficulties=("eazy",))


def test_two_envs_in_one_process_each_draw_their_own_scene():
    """MiniWorld compiles every world's static scene into the same GL display list; each
    env must still draw its own house after another env in the process built a different
    one (a lockstep recorder steps several envs in one process)."""
    a = gymnasium.make("fgbench/ImageNav-v0", resolution=32, split="val", dataset="houses")
    b = gymnasium.make("fgbench/ImageNav-v0", resolution=32, split="val", dataset="houses")
    try:
        first, _ = a.reset(seed=0, options={"episode_index": 0})
        other = b.unwrapped.episodes
        j = next(i for i, e in enumerate(other) if e["scene_id"] != a.unwrapped.episode["scene_id"])
        b.reset(seed=1, options={"episode_index": j})  # builds another house
        a.step(LEFT)
        again, *_ = a.step(RIGHT)  # back to the first pose
        assert np.array_equal(again["rgb"], first["rgb"])
    finally:
        a.close()
        b.close()
