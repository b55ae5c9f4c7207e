"""How a policy computes (baselines/compute.py): precision, memory layout, compilation.

The fp32 default is the old arithmetic exactly (same seed, same numbers); bf16 autocast
keeps the weights, the optimizer state and the loss in fp32 and stays close to fp32;
every setting is part of a run's identity; bad values are one-line errors."""

from __future__ import annotations

import copy

import gymnasium
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines import compute
from baselines.agents import build, nav_observation_space, sample_observation
from baselines.policy_agent import PolicyAgent
from baselines.trainers import demos as demo_io
from baselines.trainers import imitation
from benchmark.core import config as c
from benchmark.core.errors import UnknownNameError, UsageError
from benchmark.core.identity import profile_config, run_id
from tests.test_cli import assert_one_line_error

SPACE = nav_observation_space(32)


def _policy(agent: str = "ef", seed: int = 0):
    torch.manual_seed(seed)
    return build(agent, "default", SPACE, gymnasium.spaces.Discrete(4), memory="gru")


def _data(n: int = 32, seed: int = 0) -> demo_io.DemoTensors:
    g = torch.Generator().manual_seed(seed)
    rgb = torch.randint(0, 256, (n, 32, 32, 3), generator=g, dtype=torch.uint8)
    goal = torch.randint(0, 256, (n, 32, 32, 3), generator=g, dtype=torch.uint8)
    action = torch.randint(0, 4, (n,), generator=g)
    starts = torch.arange(0, n, 4)
    lengths = torch.full((len(starts),), 4, dtype=torch.long)
    return demo_io.DemoTensors(rgb, goal, action, action.clone(), starts, lengths)


def _fit(policy, setting=None, epochs: int = 1):
    il = c.ImitationConfig(lr=1e-3, batch_episodes=4, bptt=4, class_weighting="none")
    return imitation.fit(
        policy, _data(), il, seed=0, epochs=epochs, progress=False, setting=setting
    )


def test_auto_picks_bf16_only_where_it_is_native(monkeypatch):
    monkeypatch.setattr(compute, "cpu_has_bf16", lambda: False)
    assert compute.resolve("cpu", "auto").precision == "fp32"
    monkeypatch.setattr(compute, "cpu_has_bf16", lambda: True)
    assert compute.resolve("cpu", "auto").precision == "bf16"
    assert compute.resolve("cpu", "fp32").precision == "fp32"  # an explicit value stays


def test_cpu_flags_are_read_from_cpuinfo(monkeypatch, tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor : 0\nflags : fpu avx2 avx512f avx512_bf16\n")
    monkeypatch.setattr(compute, "Path", lambda _: info)
    compute.cpu_has_bf16.cache_clear()
    try:
        assert compute.cpu_has_bf16()
        info.write_text("processor : 0\nflags : fpu avx2\n")
        compute.cpu_has_bf16.cache_clear()
        assert not compute.cpu_has_bf16()
    finally:
        compute.cpu_has_bf16.cache_clear()


def test_bad_settings_are_one_line_errors():
    with pytest.raises(UnknownNameError, match=r"unknown precision 'fp8'.*auto, bf16, fp16, fp32"):
        compute.resolve("cpu", "fp8")
    with pytest.raises(UsageError, match="fp16 needs a CUDA device"):
        compute.resolve("cpu", "fp16")


@settings(max_examples=40, deadline=None)
@given(st.text(min_size=1, max_size=8))
def test_only_the_named_precisions_resolve(text):
    if text in compute.PRECISIONS:
        return
    with pytest.raises(UnknownNameError, match="precision"):
        compute.resolve("cpu", text)


def test_fp32_is_the_old_arithmetic_exactly():
    """The default setting changes nothing: a fit with it equals a fit without one."""
    plain, explicit = _policy(), _policy()
    a = _fit(plain)
    b = _fit(explicit, compute.resolve("cpu", "fp32"))
    assert a["val_loss"] == b["val_loss"] and a["train_acc"] == b["train_acc"]
    for (k, x), (_, y) in zip(
        plain.state_dict().items(), explicit.state_dict().items(), strict=True
    ):
        assert torch.equal(x, y), k


def test_bf16_keeps_fp32_weights_and_optimizer_and_is_deterministic():
    setting = compute.resolve("cpu", "bf16")
    first, second = _policy(), _policy()
    a, b = _fit(first, setting), _fit(second, setting)
    assert a["val_loss"] == b["val_loss"]  # same seed, same machine, same numbers
    assert all(p.dtype == torch.float32 for p in first.parameters())
    assert 0.0 < a["train_loss"] < 10.0 and 0.0 <= a["val_acc"] <= 1.0


@pytest.mark.parametrize("agent", ["ef", "baseline", "mf", "sf"])
def test_bf16_and_channels_last_stay_close_to_fp32(agent):
    policy = _policy(agent).eval()
    obs = sample_observation(SPACE, 6, "compute")
    h, prev, masks = policy.initial_hidden(6), torch.zeros(6, dtype=torch.long), torch.ones(6)
    with torch.no_grad():
        ref = policy(obs, h, prev, masks)
        with compute.resolve("cpu", "bf16").autocast():
            low = policy(obs, h, prev, masks)
        nhwc = compute.resolve("cpu", channels_last=True).prepare(copy.deepcopy(policy))
        cl = nhwc(obs, h, prev, masks)
    assert low.logits.shape == ref.logits.shape == (6, 4)
    assert (low.logits.float() - ref.logits).abs().max() < 0.05
    assert (cl.logits - ref.logits).abs().max() < 1e-4
    conv = next(m for m in nhwc.modules() if isinstance(m, torch.nn.Conv2d))
    assert conv.weight.is_contiguous(memory_format=torch.channels_last)


def test_a_bf16_agent_acts_with_fp32_state():
    setting = compute.resolve("cpu", "bf16")
    agent = PolicyAgent(_policy().eval(), compute=setting)
    obs = {k: v[0].numpy() for k, v in sample_observation(SPACE, 1, "act").items()}
    agent.reset(None, seed=3)
    actions = [agent.act(obs, {}) for _ in range(4)]
    assert all(0 <= a < 4 for a in actions)
    assert agent._hidden.dtype == torch.float32


def test_a_bf16_rollout_keeps_fp32_log_probs_and_values():
    from collections import deque

    from baselines.trainers.ppo import Carry, collect_rollout

    class Envs:  # two envs that never end an episode
        def step(self, actions):
            obs = {k: v.numpy() for k, v in sample_observation(SPACE, 2, "env").items()}
            return obs, [0.0, 1.0], [False, False], [False, False], {}

    policy = _policy()
    obs = {k: v.numpy() for k, v in sample_observation(SPACE, 2, "env").items()}
    carry = Carry(obs, policy.initial_hidden(2), torch.zeros(2, dtype=torch.long), torch.zeros(2))
    roll = collect_rollout(
        policy, Envs(), carry, 3, deque(), setting=compute.resolve("cpu", "bf16")
    )
    assert roll.seq["logp"].dtype == roll.seq["v"].dtype == torch.float32
    assert carry.hidden.dtype == torch.float32 and roll.seq["act"].shape == (3, 2)


def test_each_setting_is_part_of_a_runs_identity():
    base = profile_config(
        c.RunConfig(task="imagenav", agent="ef", trainer="dagger", profile="mini")
    )
    ids = {run_id(base)}
    for key, value in (("precision", "bf16"), ("channels_last", True), ("compile", True)):
        ids.add(run_id(c.apply_overrides(base, {f"train.{key}": value})))
    assert len(ids) == 4 and run_id(base) == "imagenav__ef__dagger__mini__seed0"


@pytest.mark.skipif(torch.cuda.is_available(), reason="fp16 is allowed where CUDA is")
def test_fp16_without_cuda_fails_before_a_run_exists(cli, results_dir):
    args = ("--task", "imagenav", "--agent", "ef", "--profile", "smoke")
    code, out, err = cli("run", *args, "--set", "train.precision=fp16")
    assert_one_line_error(code, out, err, "train.precision=fp16 needs a CUDA device", "bf16")
    assert not any((results_dir / "runs").iterdir())


@pytest.mark.slow
def test_compile_keeps_the_checkpoint_names_and_the_numbers_close():
    policy = _policy().eval()
    names = list(policy.state_dict())
    obs = sample_observation(SPACE, 2, "compile")
    h, prev, masks = policy.initial_hidden(2), torch.zeros(2, dtype=torch.long), torch.ones(2)
    with torch.no_grad():
        ref = policy(obs, h, prev, masks).logits
        compiled = compute.resolve("cpu", compile=True).prepare(policy)
        out = compiled(obs, h, prev, masks).logits
    assert list(compiled.state_dict()) == names
    assert (out - ref).abs().max() < 1e-4


def test_auto_on_cuda_is_bf16_from_ampere_on(monkeypatch):
    cuda = torch.device("cuda", 0)
    monkeypatch.setattr(torch.cuda, "get_device_capability", lambda device=None: (7, 0))
    assert compute.native_precision(cuda) == "fp32"  # V100: bf16 only emulated
    monkeypatch.setattr(torch.cuda, "get_device_capability", lambda device=None: (8, 0))
    assert compute.native_precision(cuda) == "bf16"


def test_cudnn_autotuning_only_outside_the_fp32_default(monkeypatch):
    monkeypatch.setattr(torch.backends.cudnn, "benchmark", False)
    compute.resolve("cuda", "fp32")
    assert torch.backends.cudnn.benchmark is False  # the default keeps its kernels
    compute.resolve("cuda", "bf16")
    assert torch.backends.cudnn.benchmark is True


@pytest.mark.parametrize(
    ("precision", "native", "expected"),
    [
        ("fp16", True, "fp32"),
        ("bf16", False, "fp32"),
        ("bf16", True, "bf16"),
        ("auto", True, "bf16"),
    ],
)
def test_dagger_recorders_compute_natively_on_their_cpu(monkeypatch, precision, native, expected):
    monkeypatch.setattr(compute, "cpu_has_bf16", lambda: native)
    cfg = c.RunConfig(task="imagenav", agent="ef")
    cfg = c.apply_overrides(cfg, {"train.precision": precision, "train.compile": True})
    setting = compute.for_recorders(cfg)
    assert setting.precision == expected and not setting.compile
    assert setting.device.type == "cpu"


def test_a_resume_that_resolves_otherwise_is_said(tmp_path, capsys):
    class Run:
        path = tmp_path

        def write_json(self, name, obj):
            (tmp_path / name).write_text(__import__("json").dumps(obj))

    compute.record(Run(), compute.resolve("cpu", "fp32"))
    compute.record(Run(), compute.resolve("cpu", "fp32"))
    assert capsys.readouterr().err == ""
    compute.record(Run(), compute.resolve("cpu", "bf16"))
    err = capsys.readouterr().err
    assert err.startswith("warning:") and "'bf16'" in err and len(err.splitlines()) == 1
