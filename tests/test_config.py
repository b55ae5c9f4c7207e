"""Config overrides are checked key by key and value by value."""

from __future__ import annotations

import pytest

from benchmark.core import config as c
from benchmark.core.errors import UnknownNameError, UsageError
from benchmark.core.registry import PROFILES, load_builtins


def base():
    return c.RunConfig(task="imagenav", agent="ef")


def test_paper_defaults_match_reference():
    cfg = base()
    # docs/reference.md §1: FGPrompt's PPO settings.
    p = cfg.ppo
    assert (p.lr, p.eps, p.clip_param, p.ppo_epoch, p.num_mini_batch) == (2.5e-4, 1e-5, 0.2, 2, 2)
    assert (p.num_steps, p.value_loss_coef, p.entropy_coef, p.max_grad_norm) == (
        128,
        0.5,
        0.01,
        0.2,
    )
    assert (p.gamma, p.tau, p.sync_frac, p.use_linear_lr_decay) == (0.99, 0.95, 0.6, False)
    assert (cfg.env.resolution, cfg.env.max_episode_steps, cfg.env.eval_max_episode_steps) == (
        128,
        1000,
        500,
    )
    assert cfg.train.total_steps == 500_000_000


def test_overrides_parse_types_and_copy():
    cfg = base()
    new = c.apply_overrides(
        cfg,
        {
            "ppo.lr": "1e-4",
            "train.total_steps": "5e6",
            "env.resolution": "64",
            "eval.deterministic": "false",
            "eval.splits": "houses/val, houses-large/val",
            "device": "cpu",
        },
    )
    assert new.ppo.lr == 1e-4 and new.train.total_steps == 5_000_000
    assert new.env.resolution == 64 and new.eval.deterministic is False
    assert new.eval.splits == ("houses/val", "houses-large/val") and new.device == "cpu"
    assert cfg.ppo.lr == 2.5e-4 and cfg.env.resolution == 128  # the original is untouched


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("ppo.lr", "fast", "invalid value 'fast' for --set ppo.lr: expected float"),
        ("train.total_steps", "2.5", "expected int"),
        ("eval.deterministic", "maybe", "expected true or false"),
        ("ppo.num_envs", "-2", "must be >= 0"),
        ("env.train_difficulties", "easy,eazy", "unknown bin 'eazy'.*valid bins: easy, hard"),
    ],
)
def test_bad_values(key, value, message):
    with pytest.raises(UsageError, match=message):
        c.apply_overrides(base(), {key: value})


def test_bad_key_lists_valid_keys():
    with pytest.raises(UnknownNameError) as info:
        c.apply_overrides(base(), {"ppo.lrr": "1"})
    assert "ppo.lr" in info.value.valid and "did you mean 'ppo.lr'" in str(info.value)
    assert "train.total_steps" in str(info.value)
    with pytest.raises(UnknownNameError):
        c.apply_overrides(base(), {"task": "rearrange"})  # identity is not --set-able


def test_parse_set_args():
    assert c.parse_set_args(["a.b=1", "c = x=y"]) == {"a.b": "1", "c": "x=y"}
    with pytest.raises(UsageError, match="key=value"):
        c.parse_set_args(["ppo.lr"])


def test_round_trip_dict():
    cfg = c.apply_overrides(base(), {"eval.splits": "houses/val", "ppo.lr": "0.001"})
    assert c.from_dict(c.to_dict(cfg)) == cfg


def test_every_profile_override_is_valid():
    load_builtins()
    for profile in PROFILES:
        for task in ("imagenav", "rearrange"):
            cfg = c.apply_overrides(base(), profile.resolved(task))
            assert isinstance(cfg, c.RunConfig)
    mini = PROFILES.get("mini")
    assert mini.resolved("imagenav")["env.resolution"] == 64
    assert mini.resolved("rearrange")["env.resolution"] == 128  # a task's own budget wins
    smoke = c.apply_overrides(base(), dict(PROFILES.get("smoke").overrides))
    assert smoke.env.resolution == 64 and smoke.train.total_steps < 1000


def test_training_difficulties_parse():
    new = c.apply_overrides(base(), {"env.train_difficulties": "easy, medium"})
    assert new.env.train_difficulties == ("easy", "medium")
    assert base().env.train_difficulties == ()  # the paper trains on every bin


def test_profile_trainer_defaults():
    import argparse

    from benchmark.commands.run import resolve_config

    def resolve(task, profile, trainer=None):
        ns = argparse.Namespace(task=task, agent="ef", trainer=trainer, profile=profile, seed=0,
                                overrides=[])  # fmt: skip
        return resolve_config(ns)

    assert resolve("imagenav", "paper").trainer == "ppo"
    assert resolve("imagenav", "smoke").trainer == "ppo"
    mini = resolve("imagenav", "mini")
    assert mini.trainer == "dagger" and mini.env.train_difficulties == ("easy",)
    assert resolve("imagenav", "mini", trainer="ppo").trainer == "ppo"  # --trainer wins
    rearrange = resolve("rearrange", "mini")
    assert rearrange.trainer == "dagger" and type(rearrange.env).__name__ == "RearrangeEnvConfig"
    assert not hasattr(rearrange.env, "train_difficulties")  # navigation's keys are not its own
