"""benchmark.evaluation.evaluate: one row per episode, deterministic, oracle solves."""

from __future__ import annotations

import pandas as pd

from baselines.reference import OracleAgent, RandomAgent
from benchmark.config import RunConfig
from benchmark.evaluation import COLUMNS, evaluate
from benchmark.registry import TASKS, load_builtins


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


def test_random_agent_rarely_succeeds():
    load_builtins()
    df = evaluate(_cfg("random"), TASKS.get("imagenav"), RandomAgent, progress=False)
    assert df["success"].sum() == 0 and (df["num_steps"] >= 1).all()


def test_rearrange_through_the_runner():
    """The generic evaluator drives the ManiSkill task: oracle solves, rows carry its metrics."""
    from benchmark.config import RunConfig, apply_overrides
    from benchmark.evaluation import evaluate
    from benchmark.registry import AGENTS, TASKS, load_builtins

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
