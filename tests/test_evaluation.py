"""benchmark.evaluation.evaluate: one row per episode, deterministic, oracle solves."""

from __future__ import annotations

import pandas as pd
import pytest

from baselines.reference import OracleAgent, RandomAgent
from benchmark.core.config import RunConfig
from benchmark.core.registry import TASKS, load_builtins
from benchmark.evaluation import evaluate

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out

#: Navigation's rows, in the order every recorded episodes.parquet has them.
COLUMNS = (
    "task",
    "dataset",
    "split",
    "difficulty",
    "episode_id",
    "scene_id",
    "control",
    "success",
    "spl",
    "soft_spl",
    "distance_to_goal",
    "angle_to_goal",
    "angle_success",
    "num_steps",
    "collisions",
    "return",
    "geodesic_distance",
    "path_length",
    "seed",
)


def _cfg(agent: str) -> RunConfig:
    cfg = RunConfig(task="imagenav", agent=agent, profile="smoke")
    cfg.env.resolution, cfg.env.eval_max_episode_steps = 32, 200
    cfg.eval.episodes_per_difficulty, cfg.eval.splits = 1, ("houses/val",)
    return cfg


def test_oracle_rows_and_determinism():
    load_builtins()
    spec = TASKS.get("imagenav")
    df = evaluate(_cfg("oracle"), spec, OracleAgent, progress=False)
    assert list(df.columns) == list(COLUMNS) and len(df) == 3
    assert sorted(df["difficulty"]) == ["easy", "hard", "medium"]
    assert df["success"].min() == 1.0 and df["spl"].min() > 0.8 and df["collisions"].sum() == 0
    again = evaluate(_cfg("oracle"), spec, OracleAgent, progress=False)
    pd.testing.assert_frame_equal(df, again)


class ForwardAgent:
    """Never STOPs: every episode runs into the step cap."""

    def reset(self, env, seed):
        del env, seed  # nothing to remember between episodes

    def act(self, obs, info):
        return 1


def test_a_truncated_episode_still_carries_the_task_metrics():
    """The env enforces its own cap (no gymnasium TimeLimit around it), so the last info of
    an episode that ran out of steps has every metric: a row has no NaN."""
    load_builtins()
    cfg = _cfg("random")
    cfg.env.eval_max_episode_steps = 6
    df = evaluate(cfg, TASKS.get("imagenav"), ForwardAgent, progress=False)
    assert (df["num_steps"] == 6).all() and (df["success"] == 0.0).all()
    assert not df.drop(columns=["control"]).isna().any().any()


def test_random_agent_rarely_succeeds():
    """210 episodes (5 per val scene and difficulty; ~6 s, episodes cached): the random
    agent's success rate is at most 5%, where the oracle's is 100% (test above).

    Why 5%: the agent STOPs with probability 1/4 a step (mean 4 steps, FORWARD moves 0.25 m)
    and every start is >= 1.5 m (geodesic) from the goal, 0.5 m outside the 1 m success
    radius: an easy start needs >= 2 FORWARDs toward the goal before STOP, a medium one 8.
    Measured: 0 of these 210, 1 of 420 at 140 per difficulty (0.24%); at that rate 11 or
    more successes in 210 has probability ~1e-11. A success that ignores the distance
    (100%), or a 2 m success radius (10%), fails it."""
    load_builtins()
    cfg = _cfg("random")
    cfg.env.resolution, cfg.eval.episodes_per_difficulty = 16, 70
    df = evaluate(cfg, TASKS.get("imagenav"), RandomAgent, progress=False)
    assert len(df) == 210 and df["success"].mean() <= 0.05
    # and it did call STOP (else "rarely succeeds" would hold vacuously): no episode ran to
    # the step limit; P(no STOP in 200 random steps) = 0.75**200 ~ 1e-25.
    assert (df["num_steps"] < cfg.env.eval_max_episode_steps).all()


def test_rearrange_through_the_runner():
    """The generic evaluator drives the ManiSkill task: oracle solves, rows carry its metrics."""
    from benchmark.core.config import RunConfig, apply_overrides
    from benchmark.core.registry import AGENTS, TASKS, load_builtins
    from benchmark.evaluation import evaluate

    load_builtins()
    cfg = apply_overrides(
        RunConfig(task="rearrange", agent="oracle", trainer="none", profile="smoke"),
        {"env.resolution": 64, "eval.episodes_per_difficulty": 1},
    )
    oracle = AGENTS.load("oracle")
    df = evaluate(cfg, TASKS.get("rearrange"), oracle, progress=False)
    assert list(df["difficulty"]) == ["1 moved", "2 moved", "3 moved"]
    assert df["success"].tolist() == [1.0, 1.0, 1.0]
    assert df["fixed_strict"].tolist() == [1.0, 1.0, 1.0]
    assert (df["energy_remaining"] == 0.0).all() and (df["num_decisions"] >= 3).all()
    assert {"spl", "soft_spl"}.isdisjoint(df.columns)


class _GoalSpy:
    """Records, per episode, whether the goal it was shown is the env's own goal image."""

    seen: list = []  # noqa: RUF012 - shared with the test, one process

    def reset(self, env, seed):
        self.env = env

    def act(self, obs, info):
        own = bool((obs["imagegoal"] == self.env._obs()["imagegoal"]).all())
        _GoalSpy.seen.append((self.env.episode["episode_id"], own))
        return 0  # STOP at once: one step per episode


def test_shuffled_goal_control_same_episodes_other_goal():
    load_builtins()
    spec, cfg = TASKS.get("imagenav"), _cfg("blind")
    cfg.eval.episodes_per_difficulty, cfg.eval.difficulties = 4, ("easy",)
    _GoalSpy.seen = []
    own = evaluate(cfg, spec, _GoalSpy, progress=False)
    assert all(flag for _, flag in _GoalSpy.seen) and set(own["control"]) == {""}
    _GoalSpy.seen = []
    shuffled = evaluate(cfg, spec, _GoalSpy, progress=False, control="shuffled-goal")
    assert not any(flag for _, flag in _GoalSpy.seen)  # never its own goal image
    assert set(shuffled["control"]) == {"shuffled-goal"} and set(own["difficulty"]) == {"easy"}
    same = ["episode_id", "scene_id", "seed"]
    pd.testing.assert_frame_equal(own[same], shuffled[same])


def test_unknown_control_and_difficulty_filter_errors(cli):
    code, _, err = cli(
        "run",
        "--task",
        "imagenav",
        "--agent",
        "ef",
        "--profile",
        "smoke",
        "--set",
        "eval.controls=bogus",
    )
    assert code == 2 and "unknown control 'bogus'" in err and "shuffled-goal" in err
    load_builtins()
    cfg = _cfg("oracle")
    cfg.eval.difficulties = ("trivial",)
    with pytest.raises(KeyError, match=r"unknown bin 'trivial' in eval\.difficulties"):
        evaluate(cfg, TASKS.get("imagenav"), OracleAgent, progress=False)


def test_rooms_rung_has_no_hard_bin():
    from tasks.episodes import eval_episodes

    eps = eval_episodes("rooms", "val", 2, progress=False)
    assert {e["info"]["difficulty"] for e in eps} == {"easy", "medium"}
    assert all(1.5 <= e["info"]["geodesic_distance"] <= 5.0 for e in eps)


def _fresh_ef_agent():
    """A picklable factory of a (seeded, untrained) learned agent, sampling."""
    import gymnasium
    import torch

    from baselines.agents import build, nav_observation_space
    from baselines.policy_agent import PolicyAgent

    torch.manual_seed(0)
    policy = build(
        "ef",
        "default",
        nav_observation_space(32),
        gymnasium.spaces.Discrete(4),
        device="cpu",
        memory="none",
        prev_action=False,
    )
    return PolicyAgent(policy, deterministic=False, seed=0)


@pytest.mark.parametrize("make_agent", [RandomAgent, _fresh_ef_agent], ids=["random", "ef"])
def test_one_and_two_workers_give_identical_rows(make_agent):
    load_builtins()
    cfg = _cfg("random")
    cfg.env.eval_max_episode_steps, cfg.eval.episodes_per_difficulty = 30, 2
    cfg.eval.splits = ("houses/val", "rooms/val")
    cfg.eval.difficulties = ("easy",)
    one = evaluate(cfg, TASKS.get("imagenav"), make_agent, progress=False)
    cfg.eval.workers = 2
    two = evaluate(cfg, TASKS.get("imagenav"), make_agent, progress=False)
    assert len(one) == 4
    pd.testing.assert_frame_equal(one, two)


def test_schedule_covers_every_job_once_and_keeps_scenes_together():
    from benchmark.evaluation import schedule

    # 3 scenes x 7 episodes, listed out of order
    jobs = [
        ("d", "val", i, 0, None)
        for i in (20, 3, 14, 0, 7, *range(1, 3), *range(4, 7), *range(8, 14), *range(15, 20))
    ]
    scene = {j: f"s{j[2] // 7}" for j in jobs}
    one = schedule(jobs, scene.get, 1)
    assert [j[2] for b in one for j in b] == list(range(21))  # sorted by scene, then index
    assert all(len(b) == 4 for b in one[:-1]) and len(one[-1]) == 1
    for workers in (2, 3, 5, 40):
        batches = schedule(jobs, scene.get, workers)
        flat = sorted(j[2] for b in batches for j in b)
        assert flat == list(range(21))  # each job exactly once
        assert all(0 < len(b) <= 4 for b in batches)
    two = schedule(jobs, scene.get, 2)
    # the first two batches come from the two halves: workers start in different scenes
    assert scene[two[0][0]] == "s0" and scene[two[1][0]] == "s1"
