"""Config overrides are checked key by key and value by value."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmark.core import config as c
from benchmark.core.errors import UnknownNameError, UsageError
from benchmark.core.registry import PROFILES, load_builtins
from benchmark.core.values import parse_set_args


def base():
    return c.RunConfig(task="imagenav", agent="ef")


REFERENCE = Path(__file__).resolve().parents[1] / "docs" / "reference.md"
# docs/reference.md §1, "**PPO**:" list: each item's label -> the config key it sets.
PPO_ITEMS = {
    "lr": "ppo.lr",
    "eps": "ppo.eps",
    "clip": "ppo.clip_param",
    "ppo_epoch": "ppo.ppo_epoch",
    "num_mini_batch": "ppo.num_mini_batch",
    "num_steps": "ppo.num_steps",
    "value coefficient": "ppo.value_loss_coef",
    "entropy": "ppo.entropy_coef",
    "max_grad_norm": "ppo.max_grad_norm",
    "gamma": "ppo.gamma",
    "GAE tau": "ppo.tau",
    "DD-PPO sync_frac": "ppo.sync_frac",
    "learning-rate decay": "ppo.use_linear_lr_decay",
}
# Items where the suite departs from the released config on purpose: label -> (key, the
# released value as §1 prints it, the suite's default). total steps: the paper's text
# trains 500M steps for the main table (README, benchmark/profiles.py), its config 1e9.
DEVIATIONS = {"total steps": ("train.total_steps", "1e9", 500_000_000)}


def _reference_paragraph(head: str) -> str:
    """The ``**head**:`` paragraph of docs/reference.md §1, on one line."""
    section = REFERENCE.read_text().split("\n## 1. ", 1)[1].split("\n## 2. ", 1)[0]
    return " ".join(section.split(f"**{head}**:", 1)[1].split("\n\n", 1)[0].split())


def _reference_defaults() -> dict[str, str]:
    """Config key -> the value docs/reference.md §1 gives for it, as printed there."""
    ppo_list, rest = _reference_paragraph("PPO").split(". ", 1)
    out, deviations = {}, {}
    for item in ppo_list.split(", "):  # "label value", "value label" or "no label"
        m = re.fullmatch(r"(?P<label>[A-Za-z_ -]+) (?P<value>[-+0-9.e]+)", item) or re.fullmatch(
            r"(?P<value>[-+0-9.e]+) (?P<label>[A-Za-z_ -]+)", item
        )
        if item.startswith("no "):  # "no learning-rate decay"
            label, value = item[3:], "false"
        elif m:
            label, value = m["label"], m["value"]
        else:
            raise AssertionError(f"docs/reference.md §1: cannot read PPO item {item!r}")
        if label in DEVIATIONS:
            deviations[label] = value
            continue
        assert label in PPO_ITEMS, f"docs/reference.md §1 PPO item {label!r}: map it to a key"
        out[PPO_ITEMS[label]] = value
    assert deviations == {k: v[1] for k, v in DEVIATIONS.items()}, "a deviation changed"
    out["ppo.num_envs"] = re.search(r"runs (\d+) environments per GPU", rest)[1]
    obs = _reference_paragraph("Observations")
    out["env.resolution"] = re.search(r"(\d+)x\1 RGB", obs)[1]
    steps = re.search(r"At most (\d+) steps per episode in training and (\d+) in evaluation", obs)
    out["env.max_episode_steps"], out["env.eval_max_episode_steps"] = steps[1], steps[2]
    return out


def test_paper_defaults_match_reference():
    """What a ``--profile paper`` run resolves to is what docs/reference.md §1 transcribes
    from FGPrompt's released config (parsed from the doc, not restated here), and every PPO
    setting the suite has is cited there."""
    import argparse

    from benchmark.validation import resolve_config

    load_builtins()
    paper = PROFILES.get("paper")
    # the suite's additions: the control, and exact resume for requeued cluster jobs
    assert paper.resolved("imagenav") == {
        "eval.controls": ("shuffled-goal",),
        "train.exact_resume": True,
    }
    assert set(paper.trainers.values()) == {"ddppo"}  # the paper's trainer for navigation
    ns = argparse.Namespace(
        task="imagenav", agent="ef", trainer=None, profile="paper", seed=0, overrides=[]
    )
    cfg = resolve_config(ns)
    plain = c.RunConfig(task="imagenav", agent="ef", trainer="ddppo", profile="paper")
    assert cfg == c.apply_overrides(
        plain, {"eval.controls": "shuffled-goal", "train.exact_resume": "true"}
    )
    have = c.flatten(c.to_dict(cfg))
    reference = _reference_defaults()
    # the suite's fine-tuning keys (trainer ppo-ft) are not the paper's: by default PPO
    # starts from a random init, as the paper's, and the critic warm-up then does nothing
    fine_tune = {"ppo.init_from", "ppo.critic_warmup_updates"}
    assert have["ppo.init_from"] == ""
    assert {k for k in have if k.startswith("ppo.")} - fine_tune <= set(reference)
    for key, printed in reference.items():
        # The printed value read as `--set key=printed` would: it must leave the default as is.
        value = c.flatten(c.to_dict(c.apply_overrides(cfg, {key: printed})))[key]
        assert value == have[key], f"{key}: default {have[key]!r}, reference.md §1 {printed}"
    for key, _, ours in DEVIATIONS.values():
        assert have[key] == ours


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
    assert parse_set_args(["a.b=1", "c = x=y"]) == {"a.b": "1", "c": "x=y"}
    with pytest.raises(UsageError, match="key=value"):
        parse_set_args(["ppo.lr"])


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

    from benchmark.validation import resolve_config

    def resolve(task, profile, trainer=None):
        ns = argparse.Namespace(
            task=task, agent="ef", trainer=trainer, profile=profile, seed=0, overrides=[]
        )
        return resolve_config(ns)

    assert resolve("imagenav", "paper").trainer == "ddppo"
    assert resolve("rearrange", "paper").trainer == "dagger"  # the paper's IL baseline
    assert resolve("imagenav", "smoke").trainer == "ppo"
    mini = resolve("imagenav", "mini")
    assert mini.trainer == "dagger" and mini.env.train_difficulties == ("easy",)
    assert resolve("imagenav", "mini", trainer="ppo").trainer == "ppo"  # --trainer wins
    rearrange = resolve("rearrange", "mini")
    assert rearrange.trainer == "dagger" and type(rearrange.env).__name__ == "RearrangeEnvConfig"
    assert not hasattr(rearrange.env, "train_difficulties")  # navigation's keys are not its own


def test_the_policy_section_starts_at_its_trainers_defaults_and_its_profiles_choice():
    """One model section for every trainer: the paper's GRU fed the previous action, the
    imitation trainers (and a fine-tune of one) without the previous action, and mini's
    feedforward head for its imitation trainers only; PPO under mini keeps the GRU."""
    from benchmark.core.identity import profile_config

    def cfg(trainer, profile="paper"):
        return profile_config(
            c.RunConfig(task="imagenav", agent="ef", trainer=trainer, profile=profile)
        )

    assert cfg("ppo").policy == cfg("ddppo").policy == c.PolicyConfig()
    assert c.PolicyConfig() == c.PolicyConfig(memory="gru", prev_action=True, frame_stack=1)
    for trainer in ("bc", "dagger", "ppo-ft"):
        assert cfg(trainer).policy == c.PolicyConfig(prev_action=False)
        assert cfg(trainer, "mini").policy == c.PolicyConfig(memory="none", prev_action=False)
    assert cfg("ppo", "mini").policy == c.PolicyConfig()
    assert not hasattr(c.ImitationConfig(), "memory")  # one home: not under il any more


@pytest.mark.parametrize("old", sorted(c.MOVED_KEYS))
def test_a_moved_key_names_its_new_home(old):
    with pytest.raises(UsageError, match=f"--set {re.escape(old)}: this setting is now policy"):
        c.apply_overrides(base(), {old: "1"})


def _legacy(trainer: str, **il) -> dict:
    """A config dict as written before the policy section: its fields under ``il``."""
    data = c.to_dict(c.RunConfig(task="imagenav", agent="ef", trainer=trainer, profile="mini"))
    del data["policy"]
    data["il"].update(il)
    return data


@settings(max_examples=40, deadline=None)
@given(
    trainer=st.sampled_from(["ppo", "ddppo", "ppo-ft", "bc", "dagger", "none"]),
    memory=st.sampled_from(c.MEMORIES),
    prev=st.booleans(),
    frames=st.one_of(st.none(), st.integers(1, 4)),
)
def test_a_record_from_before_the_policy_section_reads_as_the_policy_it_built(
    trainer, memory, prev, frames
):
    """An imitation run (or a fine-tune) built what its ``il`` keys said; PPO and DD-PPO
    built the paper's GRU whatever they said, and a reference agent builds none."""
    il = {"memory": memory, "prev_action_input": prev}
    il |= {"frame_stack": frames} if frames is not None else {}
    data = _legacy(trainer, **il)
    cfg = c.from_dict(data)
    if trainer in ("bc", "dagger", "ppo-ft"):
        assert cfg.policy == c.PolicyConfig(memory, prev, frames or 1)
    else:
        assert cfg.policy == c.RunConfig(task="imagenav", agent="ef", trainer=trainer).policy
    flat = c.stored_flat(data)
    assert {k: v for k, v in flat.items() if k.startswith("policy.")} == {
        f"policy.{k}": v for k, v in c.to_dict(cfg.policy).items()
    }
    assert not any(key in flat for key in c.MOVED_KEYS)
    assert c.from_dict(c.to_dict(cfg)) == cfg  # written now, read back alike
