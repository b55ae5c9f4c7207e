"""PPO end to end on a toy task: runs, logs, checkpoints, resumes, refuses bad checkpoints."""

from __future__ import annotations

import pytest
import torch

from benchmark.core import config as c
from benchmark.core.errors import UsageError
from benchmark.core.runs import Run, run_id

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out


@pytest.fixture
def toy(toy_task, monkeypatch):
    monkeypatch.setenv("FGBENCH_SYNC_VECTOR", "1")  # in-process envs: fast and simple


def toy_cfg(total=64, agent="ef", **over):
    cfg = c.RunConfig(task="toy", agent=agent, profile="smoke")
    base = {
        "env.resolution": 64,
        "env.max_episode_steps": 8,
        "ppo.num_envs": 2,
        "ppo.num_steps": 8,
        "ppo.num_mini_batch": 2,
        "train.total_steps": total,
        "train.checkpoint_interval": 32,
        "train.log_interval": 1,
        "device": "cpu",
    }
    return c.apply_overrides(cfg, {**base, **over})


def test_train_checkpoint_resume(toy, results_dir):
    from baselines import checkpoint as ckpt
    from baselines.trainers import ppo

    cfg = toy_cfg(total=32)
    run = Run.open(cfg)
    make_agent = ppo.train(cfg, run, progress=False)
    payload = ckpt.load(run.path / "checkpoint.pt", expect=c.to_dict(cfg))
    assert payload["step"] == 32 and payload["update"] == 2
    curve = (run.path / "curve.csv").read_text().splitlines()
    assert curve[0].startswith("step,update,fps") and len(curve) == 3
    agent = make_agent()
    assert agent.policy.num_actions == 4  # the checkpoint rebuilds the same agent

    # resume: a longer budget continues from step 32, not from scratch (the same record,
    # as when a profile's budget grows; from the command line a --set budget is another run)
    longer = toy_cfg(total=64)
    assert run_id(longer) != run.id
    before = {k: v.clone() for k, v in payload["policy"].items()}
    with pytest.raises(UsageError, match=r"a larger train\.total_steps is allowed"):
        Run.open(toy_cfg(total=16), resume=True, name=run.id)  # a budget is never lowered
    ppo.train(longer, Run.open(longer, resume=True, name=run.id), progress=False)
    again = Run.open(longer, resume=True, name=run.id)
    assert again.read_json("config.json")["train"]["total_steps"] == 64
    after = ckpt.load(run.path / "checkpoint.pt")
    assert after["step"] == 64 and after["update"] == 4
    assert any(not torch.equal(before[k], after["policy"][k]) for k in before)


def test_corrupt_and_mismatched_checkpoints(toy, results_dir):
    from baselines import checkpoint as ckpt
    from baselines.trainers import ppo

    cfg = toy_cfg(total=16, **{"train.checkpoint_interval": 16})
    run = Run.open(cfg)
    ppo.train(cfg, run, progress=False)
    path = run.path / "checkpoint.pt"
    other = c.to_dict(toy_cfg(agent="mf"))
    with pytest.raises(UsageError, match=r"belongs to another run \(agent: 'ef' != 'mf'\)"):
        ckpt.load(path, expect=other)
    from baselines.agents import build

    wrong = build("mf", "default", *ckpt.load(path)["spaces"])
    with pytest.raises(UsageError, match="does not fit this agent"):
        ckpt.load_policy_state(wrong, ckpt.load(path)["policy"], path)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(UsageError, match="corrupt or truncated"):
        ppo.train(cfg, run, progress=False)
    path.write_bytes(b"not a checkpoint at all")
    with pytest.raises(UsageError, match="corrupt"):
        ckpt.load(path)
    with pytest.raises(UsageError, match="does not exist"):
        ckpt.load(path.with_name("nope.pt"))


def test_same_seed_same_parameters(toy, results_dir, tmp_path):
    from baselines import checkpoint as ckpt
    from baselines.trainers import ppo

    states = []
    for sub in ("a", "b"):
        cfg = toy_cfg(total=16, **{"train.checkpoint_interval": 16})
        run = Run.open(cfg, root=tmp_path / sub)
        ppo.train(cfg, run, progress=False)
        states.append(ckpt.load(run.path / "checkpoint.pt")["policy"])
    assert all(torch.equal(states[0][k], states[1][k]) for k in states[0])


class _Killed(Exception):
    pass


def _final_policy(cfg, root, monkeypatch, kill_after: int | None = None):
    """Train ``cfg`` under ``root``; with ``kill_after``, the run dies right after writing
    that many checkpoints and is resumed from the last one. The final checkpoint's policy."""
    from baselines import checkpoint as ckpt
    from baselines.trainers import ppo

    run = Run.open(cfg, root=root)
    if kill_after is not None:
        real, calls = ckpt.save, []

        def save_then_die(path, **state):
            real(path, **state)
            calls.append(state["step"])
            if len(calls) == kill_after:
                raise _Killed

        monkeypatch.setattr(ckpt, "save", save_then_die)
        with pytest.raises(_Killed):
            ppo.train(cfg, run, progress=False)
        monkeypatch.setattr(ckpt, "save", real)
        assert ckpt.load(run.path / "checkpoint.pt")["step"] == calls[-1] < 64
        run = Run.open(cfg, resume=True, name=run.id, root=root)
    ppo.train(cfg, run, progress=False)
    payload = ckpt.load(run.path / "checkpoint.pt")
    assert payload["step"] == 64
    return payload["policy"]


def test_exact_resume_repeats_the_uninterrupted_run_bit_for_bit(toy, tmp_path, monkeypatch):
    """``train.exact_resume``: a run killed after a mid-training checkpoint and resumed from
    it ends with the uninterrupted run's weights, exactly; without it (the default) the
    resumed run starts fresh episodes and ends elsewhere."""
    ends = {}
    for exact in (True, False):
        cfg = toy_cfg(**{"train.checkpoint_interval": 16, "train.exact_resume": exact})
        whole = _final_policy(cfg, tmp_path / f"whole-{exact}", monkeypatch)
        resumed = _final_policy(cfg, tmp_path / f"resumed-{exact}", monkeypatch, kill_after=2)
        ends[exact] = all(torch.equal(whole[k], resumed[k]) for k in whole)
    assert ends == {True: True, False: False}


def test_exact_resume_makes_the_checkpoint_interval_part_of_the_run_id(toy):
    plain, exact = toy_cfg(), toy_cfg(**{"train.exact_resume": True})
    other = {"train.checkpoint_interval": 48}
    assert run_id(c.apply_overrides(plain, other)) == run_id(plain)
    assert run_id(c.apply_overrides(exact, other)) != run_id(exact)


def test_ppo_builds_the_policy_its_policy_section_names(toy, results_dir):
    """PPO from scratch builds what ``policy.*`` says (the paper's GRU fed the previous
    action by default; once it ignored the imitation section's architecture fields), and
    a resume rebuilds what its checkpoint holds."""
    from baselines import checkpoint as ckpt
    from baselines.trainers import ppo

    built = {}
    for name, over in (("paper", {}), ("ff", {"policy.memory": "none", "policy.prev_action": "0"})):
        cfg = toy_cfg(total=16, **over)
        run = Run.open(cfg)
        policy = ppo.train(cfg, run, progress=False)().policy
        built[name] = (policy.rnn is not None, policy.prev_action_embedding is not None)
        assert ckpt.load(run.path / "checkpoint.pt")["build_kwargs"] == cfg.policy.build_kwargs()
    assert built == {"paper": (True, True), "ff": (False, False)}


def test_ddppo_refuses_without_torchrun(toy, results_dir, monkeypatch):
    from baselines.trainers import ddppo

    monkeypatch.delenv("RANK", raising=False)
    with pytest.raises(UsageError, match="torchrun"):
        ddppo.train(toy_cfg(), None, progress=False)


def test_collect_rollout_shapes_carry_and_early_stop(toy):
    from collections import deque

    from baselines.agents import build
    from baselines.trainers.envs import make_vector_env
    from baselines.trainers.ppo import Carry, collect_rollout
    from benchmark.core.registry import TASKS

    cfg = toy_cfg()
    envs = make_vector_env(TASKS.get("toy"), cfg, split="train", num_envs=2)
    try:
        policy = build(
            "ef", "default", envs.single_observation_space, envs.single_action_space, device="cpu"
        )
        obs, _ = envs.reset(seed=0)
        carry = Carry(
            obs, policy.initial_hidden(2), torch.zeros(2, dtype=torch.long), torch.zeros(2)
        )
        recent: deque = deque(maxlen=100)
        roll = collect_rollout(policy, envs, carry, 12, recent)
        assert roll.obs["rgb"].shape == (12, 2, 64, 64, 3) and roll.seq["r"].shape == (12, 2)
        assert torch.equal(roll.seq["masks"][0], torch.zeros(2))  # the first step starts episodes
        assert torch.equal(roll.seq["prev"][1:], roll.seq["act"][:-1])  # prev = last action
        assert torch.equal(carry.prev, roll.seq["act"][-1]) and len(recent) >= 2  # cap 8 < 12
        assert not torch.equal(roll.hidden0, carry.hidden)  # the carry moved on
        short = collect_rollout(policy, envs, carry, 12, recent, stop=lambda t: t >= 3)
        assert short.seq["act"].shape == (3, 2)  # stopped early (DD-PPO preemption)
    finally:
        envs.close()


def test_fine_tune_starts_from_the_imitation_policy_and_warms_up_the_critic(
    toy, results_dir, tmp_path, monkeypatch
):
    """``ppo.init_from``: PPO builds the imitation run's architecture (feedforward, no
    previous action) from its weights; during the critic warm-up only the critic's weights
    move (the running observation statistics keep accumulating, as in every PPO update);
    afterwards the actor learns too. A source that is not a finished run, or another
    agent's, is a one-line error."""
    from baselines import checkpoint as ckpt
    from baselines.trainers import bc, ppo

    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))
    il_over = {
        "il.demos": "6",
        "il.epochs": "1",
        "il.batch_episodes": "4",
        "il.bptt": "1",
        "policy.memory": "none",
    }
    src_cfg = c.apply_overrides(
        c.RunConfig(task="toy", agent="ef", trainer="bc", profile="smoke"),
        {"env.resolution": 64, "env.max_episode_steps": 8, "device": "cpu", **il_over},
    )
    src_run = Run.open(src_cfg)
    bc.train(src_cfg, src_run, progress=False)
    source = ckpt.load(src_run.path / "checkpoint.pt")["policy"]

    def fine_tune(total, warmup):
        cfg = toy_cfg(
            total=total,
            **{
                "ppo.init_from": str(src_run.path / "checkpoint.pt"),
                "ppo.critic_warmup_updates": warmup,
                "policy.memory": "none",  # the source's policy
                "policy.prev_action": "false",
            },
        )
        cfg = c.RunConfig(**{**vars(cfg), "trainer": "ppo-ft", "seed": warmup})
        run = Run.open(cfg)
        make_agent = ppo.train(cfg, run, progress=False)
        return make_agent().policy, ckpt.load(run.path / "checkpoint.pt")["policy"]

    policy, warmed = fine_tune(total=32, warmup=2)  # 2 updates, both warm-up
    assert policy.rnn is None and policy.prev_action_embedding is None
    params = {name for name, _ in policy.named_parameters()}  # not the running obs statistics
    moved = {k for k in params if not torch.equal(source[k], warmed[k])}
    assert moved == {"critic.weight", "critic.bias"}, moved
    _, tuned = fine_tune(total=32, warmup=1)  # the second update trains the actor too
    assert any(not torch.equal(source[k], tuned[k]) for k in source if k.startswith("actor."))

    with pytest.raises(UsageError, match="no finished run's checkpoint"):
        ppo.init_source(toy_cfg(**{"ppo.init_from": "toy__ef__bc__smoke__seed0"}), ())
    with pytest.raises(UsageError, match="this run's policy section"):  # a GRU in its place
        ppo.init_source(toy_cfg(**{"ppo.init_from": str(src_run.path / "checkpoint.pt")}), None)
    with pytest.raises(UsageError, match="its agent is 'ef', this run's 'mf'"):
        ppo.init_source(
            toy_cfg(agent="mf", **{"ppo.init_from": str(src_run.path / "checkpoint.pt")}), ()
        )
