"""The ManiSkill tabletop rearrangement task: metrics, episodes, the env and its agents.

Metric tests use hand-made boxes and energies (no simulator). Env tests share one env per
module (a build plus the first render, which compiles lavapipe's shaders, costs seconds)
at 64x64; run with stdin closed (``< /dev/null``) so that no ManiSkill prompt can wait.
"""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

from benchmark.core import graphics
from benchmark.core.errors import GraphicsUnavailableError, UsageError
from tasks import rearrange_metrics as m

# ManiSkill 3.0.1 calls np.isnan on a torch action every control step (numpy 2 deprecation).
pytestmark = [
    pytest.mark.filterwarnings("ignore:__array_wrap__:DeprecationWarning"),
    pytest.mark.e2e,  # ManiSkill/SAPIEN scenes: left out of the quick tier
]

CUBE = (0.0, 0.0, 0.0, 0.04, 0.04, 0.04)


def shifted(box, dx=0.0, dy=0.0, dz=0.0):
    d = np.array([dx, dy, dz] * 2)
    return tuple((np.asarray(box) + d).tolist())


# ----------------------------------------------------------------------------- metrics


def test_rearrange_box_iou_hand_made():
    assert m.box_iou(CUBE, CUBE) == pytest.approx(1.0)
    assert m.box_iou(CUBE, shifted(CUBE, dx=0.02)) == pytest.approx(1 / 3)  # 0.5 / 1.5
    assert m.box_iou(CUBE, shifted(CUBE, dx=0.02, dy=0.02)) == pytest.approx(1 / 7)
    assert m.box_iou(CUBE, shifted(CUBE, dx=0.05)) == 0.0
    assert m.box_iou(CUBE, shifted(CUBE, dz=0.2)) == 0.0  # held above its goal: no overlap


def test_rearrange_box_from_pose_rotates_the_footprint():
    yaw90 = m.quaternion_matrix((np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)))
    box = m.box_from_pose((0.1, 0.0, 0.02), yaw90, (0.03, 0.015, 0.02))
    assert np.allclose(box, (0.085, -0.03, 0.0, 0.115, 0.03, 0.04))
    assert np.allclose(m.quaternion_matrix((1, 0, 0, 0)), np.eye(3))


def test_rearrange_object_energy_terms():
    assert m.object_energy(CUBE, CUBE) == 0.0
    # IoU >= 0.5 counts as in place; IoU 1/3 leaves 0.5 * (1 - (1/3) / 0.5) = 1/6.
    assert m.object_energy(CUBE, shifted(CUBE, dx=0.01)) == 0.0  # IoU 0.6
    assert m.object_energy(CUBE, shifted(CUBE, dx=0.02)) == pytest.approx(1 / 6)
    # Disjoint: 0.5 + 0.5 * min(corner distance / 0.2 m, 1); corners 0.06 m apart.
    assert m.min_corner_distance(CUBE, shifted(CUBE, dx=0.1)) == pytest.approx(0.06)
    assert m.object_energy(CUBE, shifted(CUBE, dx=0.1)) == pytest.approx(0.5 + 0.5 * 0.3)
    assert m.object_energy(CUBE, shifted(CUBE, dx=1.0)) == pytest.approx(1.0)
    assert m.object_energy(CUBE, shifted(CUBE, dx=0.1), distance_scale=2.0) == pytest.approx(
        0.5 + 0.5 * 0.03
    )


def test_rearrange_episode_metrics_all_fixed():
    out = m.episode_metrics([0.0, 0.8, 0.0, 0.6], [0.0, 0.0, 0.0, 0.0])
    assert out["success"] == 1.0 and out["fixed_strict"] == 1.0
    assert out["energy_start"] == pytest.approx(1.4) and out["energy_remaining"] == 0.0
    assert out["num_misplaced_start"] == 2 and out["num_misplaced_end"] == 0


def test_rearrange_episode_metrics_partly_fixed():
    out = m.episode_metrics([0.0, 0.8, 0.6], [0.0, 0.0, 0.3])
    assert out["success"] == 0.0 and out["fixed_strict"] == pytest.approx(0.5)
    assert out["energy_remaining"] == pytest.approx(0.3 / 1.4)


def test_rearrange_fixed_one_but_disturbed_another_is_not_fixed_strict():
    out = m.episode_metrics([0.8, 0.0, 0.0], [0.0, 0.2, 0.0])
    assert out["fixed_strict"] == 0.0 and out["success"] == 0.0
    assert out["energy_remaining"] == pytest.approx(0.25)


def test_rearrange_episode_metrics_edge_cases():
    calm = m.episode_metrics([0.0, 0.0], [0.0, 0.0])
    assert calm["success"] == 1.0 and calm["fixed_strict"] == 1.0
    assert calm["energy_remaining"] == 0.0
    worse = m.episode_metrics([0.5, 0.0], [1.0, 0.0])
    assert worse["energy_remaining"] == pytest.approx(2.0)  # E > 1: made things worse
    with pytest.raises(ValueError, match="energies"):
        m.episode_metrics([0.1], [0.1, 0.2])


# ----------------------------------------------------------------------------- episodes


@pytest.fixture(scope="module")
def rearrange():
    """The task module (imports ManiSkill, so only for the tests that need it)."""
    import tasks.rearrange

    return tasks.rearrange


def test_rearrange_layout_is_deterministic_and_valid(rearrange):
    a = rearrange.sample_layout("val", 7, 0)
    assert a == rearrange.sample_layout("val", 7, 0)
    assert a != rearrange.sample_layout("train", 7, 0)
    assert a != rearrange.sample_layout("val", 7, 1)
    for index in range(50):
        lay = rearrange.sample_layout("val", index, 0)
        moved = lay["misplaced"]
        assert 1 <= len(moved) <= 3 and len(set(lay["goal_cells"])) == 5
        assert len(set(lay["colours"])) == 5 and len(set(lay["shapes"])) < 5  # distractors
        assert all(lay["start_cells"][k] not in lay["goal_cells"] for k in moved)
        assert len(set(lay["start_cells"])) == 5


def test_the_harder_split_moves_four_or_five_objects(rearrange):
    counts = [len(rearrange.sample_layout("val-hard", i, 0)["misplaced"]) for i in range(60)]
    assert set(counts) == {4, 5}
    assert rearrange.sample_layout("val-hard", 3, 0) != rearrange.sample_layout("val", 3, 0)
    plan = rearrange.RearrangeEnv.eval_plan("tabletop", "val-hard", 2)
    assert [e["info"]["difficulty"] for e in plan] == ["4 moved"] * 2 + ["5 moved"] * 2
    assert {e["reset"]["split"] for e in plan} == {"val-hard"}
    val = rearrange.RearrangeEnv.eval_plan("tabletop", "val", 1)
    assert [e["info"]["difficulty"] for e in val] == ["1 moved", "2 moved", "3 moved"]


def test_rearrange_unknown_split_raises_usage_error(rearrange):
    with pytest.raises(UsageError, match=r"unknown split 'test'.*valid splits: train, val"):
        rearrange.sample_layout("test", 0, 0)
    with pytest.raises(UsageError, match="unknown split"):
        rearrange.RearrangeEnv(split="tset")
    with pytest.raises(UsageError, match="num_objects"):
        rearrange.RearrangeEnv(num_objects=0)


def test_rearrange_missing_vulkan_is_one_line_error(rearrange, monkeypatch):
    monkeypatch.setenv("FGBENCH_LIBVULKAN", "libvulkan-not-here.so.9")
    graphics.require_vulkan.cache_clear()
    try:
        hint = re.escape("scripts/setup-system.sh")
        with pytest.raises(GraphicsUnavailableError, match=hint) as err:
            rearrange.RearrangeEnv()
        assert "\n" not in str(err.value)
    finally:
        graphics.require_vulkan.cache_clear()


def test_rearrange_registered_and_import_stays_cheap():
    code = (
        "import sys, tasks; from benchmark.core.registry import TASKS; import gymnasium; "
        "s = TASKS.get('rearrange'); "
        "assert s.renderer == 'vulkan' and s.gym_id == 'fgbench/Rearrange-v0'; "
        "assert s.entry_point == 'tasks.rearrange:RearrangeEnv'; "
        "assert 'fgbench/Rearrange-v0' in gymnasium.registry; "
        "assert 'mani_skill' not in sys.modules and 'sapien' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, stdin=subprocess.DEVNULL)


# ----------------------------------------------------------------------------- the env


@pytest.fixture(scope="module")
def env(rearrange):
    env = rearrange.RearrangeEnv(resolution=64)
    yield env
    env.close()


def rollout(env, policy, index, seed=0, split="val"):
    """Run one episode; returns (last info, images, total reward)."""
    obs, info = env.reset(seed=seed, options={"episode_index": index, "split": split})
    images, total, t = [obs["rgb"]], 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(env, t))
        images.append(obs["rgb"])
        total, t = total + reward, t + 1
        if terminated or truncated:
            return info, images, total


def oracle(env, t):
    return env.oracle_action()


def blind(env, t):
    """Ignores both images: a fixed pick/place sweep over the grid, then done."""
    g = env.action_space.n // 2
    if t == env.max_decisions - 1:
        return 2 * g
    return (7 * (t // 2)) % g if t % 2 == 0 else g + (7 * (t // 2) + 3) % g


def test_rearrange_check_env(env):
    from gymnasium.utils.env_checker import check_env

    check_env(env, skip_render_check=True)


def test_rearrange_observations(env):
    obs, info = env.reset(seed=0, options={"episode_index": 0, "split": "val"})
    assert set(obs) == {"rgb", "imagegoal"} and env.observation_space.contains(obs)
    assert obs["rgb"].shape == (64, 64, 3) and obs["rgb"].dtype == np.uint8
    assert not np.array_equal(obs["rgb"], obs["imagegoal"])  # something was shuffled
    assert obs["rgb"].std() > 5  # a rendered scene, not a blank frame
    assert info["num_misplaced_start"] >= 1 and env.action_space.n == 41


def test_rearrange_noop_decisions_cost_no_physics(env):
    env.reset(seed=0, options={"episode_index": 1, "split": "val"})
    occupied = set(env.layout["start_cells"])
    empty = next(c for c in range(20) if c not in occupied)
    before = env.image.copy()
    for action in (empty, 20 + empty):  # pick on an empty cell; place with nothing held
        _, reward, terminated, truncated, info = env.step(action)
        assert reward == 0.0 and not (terminated or truncated) and not info["holding"]
    assert env.physics_steps == 0 and np.array_equal(env.image, before)


def test_rearrange_action_mask_allows_only_decisions_that_change_the_scene(env):
    _, info = env.reset(seed=0, options={"episode_index": 1, "split": "val"})
    occupied = sorted(env.layout["start_cells"])
    mask = info["action_mask"]
    assert mask.shape == (41,) and mask.dtype == bool and mask[40]
    assert np.flatnonzero(mask[:20]).tolist() == occupied and not mask[20:40].any()
    cell = occupied[0]
    _, _, _, _, info = env.step(cell)  # pick
    assert info["holding"] and not info["action_mask"][:20].any()
    places = np.flatnonzero(info["action_mask"][20:40]).tolist()
    assert cell not in places  # no undo
    assert sorted(places) == [c for c in range(20) if c not in occupied]
    _, _, _, _, info = env.step(20 + places[0])  # place
    assert not info["holding"]
    assert np.flatnonzero(info["action_mask"][:20]).tolist() == sorted(
        [c for c in occupied if c != cell] + [places[0]]
    )


def test_masked_agents_choose_only_allowed_actions():
    import torch

    from baselines.policy_agent import masked_logits
    from baselines.reference import RandomAgent

    mask = np.zeros(41, dtype=bool)
    mask[[3, 7, 40]] = True
    logits = masked_logits(torch.zeros(1, 41), mask)
    assert torch.isinf(logits).sum() == 38 and logits.argmax(-1).item() in (3, 7, 40)
    with pytest.raises(ValueError, match="allows nothing"):
        masked_logits(torch.zeros(1, 41), np.zeros(41, dtype=bool))

    class Env:
        action_space = type("S", (), {"n": 41})()

    agent = RandomAgent()
    agent.reset(Env(), seed=0)
    assert {agent.act({}, {"action_mask": mask}) for _ in range(60)} == {3, 7, 40}


def test_rearrange_same_seed_same_images_and_infos(env):
    first = rollout(env, oracle, index=4, seed=3)
    rollout(env, blind, index=5)  # other physics in between must not leak into the replay
    second = rollout(env, oracle, index=4, seed=3)
    assert np.array_equal(first[0].pop("action_mask"), second[0].pop("action_mask"))
    assert first[0] == second[0]  # every metric, decision and physics-step count
    assert len(first[1]) == len(second[1])
    assert np.array_equal(first[1][0], second[1][0])  # the episode's start image
    # Known limit: PhysX CPU keeps contact caches across resets, so after other episodes
    # a grasped object may sit a hair differently in the fingers; the outcome does not
    # change, but a few pixels of the held object can.
    for a, b in zip(first[1][1:], second[1][1:], strict=True):
        assert np.mean(np.any(a != b, axis=-1)) < 0.02


def test_rearrange_oracle_solves_episodes(env):
    infos = []
    for index, split in ((0, "val"), (1, "val"), (2, "val"), (0, "val-hard")):
        info, _, total = rollout(env, oracle, index, split=split)
        infos.append(info)
        # The reward is the energy decrease, so it sums to start - end energy.
        assert total == pytest.approx(info["energy_start"] - info["energy_end"], abs=1e-9)
    assert np.mean([i["success"] for i in infos]) >= 0.95
    keys = {"success", "fixed_strict", "energy_start", "energy_end", "energy_remaining"}
    keys |= {"num_decisions", "num_misplaced_start", "num_physics_steps"}
    assert keys <= set(infos[0]) and infos[-1]["num_misplaced_start"] >= 4
    assert all(i["num_decisions"] <= 2 * i["num_misplaced_start"] + 1 for i in infos)
    assert all(i["num_physics_steps"] > 0 for i in infos)


def test_rearrange_blind_and_done_agents_fail(env):
    info, _, _ = rollout(env, lambda e, t: e.done_action, index=0)
    assert info["success"] == 0.0 and info["energy_remaining"] == pytest.approx(1.0)
    assert info["num_decisions"] == 1 and info["num_physics_steps"] == 0
    info, _, _ = rollout(env, blind, index=2)
    assert info["success"] == 0.0 and info["num_decisions"] == env.max_decisions


def test_rearrange_bad_actions_raise_usage_errors(env):
    env.reset(seed=0, options={"episode_index": 0, "split": "val"})
    for bad in (41, -1, 2.5, True, "pick", None):
        with pytest.raises(UsageError, match=r"action must be an int in 0\.\.40"):
            env.step(bad)
    env.step(np.int64(40))  # numpy integers are fine; this one ends the episode
    with pytest.raises(UsageError, match="call reset"):
        env.step(0)
    with pytest.raises(UsageError, match="unknown split 'tset'"):
        env.reset(seed=0, options={"split": "tset"})
    with pytest.raises(UsageError, match="unknown reset option"):
        env.reset(seed=0, options={"episode": 3})
    with pytest.raises(UsageError, match="episode_index"):
        env.reset(seed=0, options={"episode_index": -2})


@pytest.mark.slow
def test_rearrange_oracle_solves_95_percent_of_40_val_episodes(env):
    infos = [rollout(env, oracle, index)[0] for index in range(40)]
    assert np.mean([i["success"] for i in infos]) >= 0.95
    assert np.mean([i["fixed_strict"] for i in infos]) >= 0.95


@pytest.mark.slow
def test_rearrange_blind_rarely_succeeds_on_20_val_episodes(env):
    infos = [rollout(env, blind, index)[0] for index in range(20)]
    assert np.mean([i["success"] for i in infos]) <= 0.1
