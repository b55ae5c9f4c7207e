"""CPU benchmarks of the learned agents and the SIFT matchers (pytest-benchmark).

Run with ``pytest tests/perf/test_bench_agents.py --benchmark-only -p no:cacheprovider``.
Agents: one rollout step (eval, no grad, goal cache reused) and one training
forward+backward (``evaluate_actions`` over 32 samples), batch 32 at the paper's 128x128.
Matchers: 32 observation/goal pairs at 128 px, the analog of the paper's supp. Table 1
(SIFT on CPU 20 FPS vs SuperPoint+SuperGlue on GPU 400 FPS, in-simulator training FPS).
Each ``extra_info`` records samples per second.

Timings use ONE torch thread unless ``FGBENCH_BENCH_THREADS`` says otherwise: on the shared
2-core machine, two OpenMP threads competing with other jobs made the same forward pass
5-10x slower (busy-waiting barriers), while one thread stays stable. Quiet 2-core figures
are up to ~2x better for the convolution-bound agents.
"""

from __future__ import annotations

import os

import cv2
import gymnasium
import numpy as np
import pytest
import torch

from baselines.agents import build, nav_observation_space, sample_observation
from baselines.matchers import OpenCVSIFTMatcher, TorchSIFTMatcher
from benchmark.core.seeding import rng

BATCH = 32
SIZE = 128
AGENTS = [
    ("baseline", "default"),
    ("tied", "default"),
    ("ef", "default"),
    ("ef", "r50"),
    ("mf", "default"),
    ("sf", "default"),
    ("sf", "torch"),
]


@pytest.fixture(autouse=True, scope="module")
def _threads():
    before = torch.get_num_threads()
    torch.set_num_threads(int(os.environ.get("FGBENCH_BENCH_THREADS", "1")))
    yield
    torch.set_num_threads(before)


def _setup(name, variant):
    torch.manual_seed(0)
    space = nav_observation_space(SIZE)
    policy = build(name, variant, space, gymnasium.spaces.Discrete(4), device="cpu")
    obs = sample_observation(space, BATCH, "bench", name)
    return policy, obs


def _rate(benchmark, n):
    benchmark.extra_info["samples_per_s"] = round(n / benchmark.stats.stats.mean, 1)


@pytest.mark.parametrize("name,variant", AGENTS, ids=[f"{n}:{v}" for n, v in AGENTS])
def test_rollout_forward_b32(benchmark, name, variant):
    policy, obs = _setup(name, variant)
    policy.eval()
    hidden = policy.initial_hidden(BATCH)
    prev, masks = torch.ones(BATCH).long(), torch.ones(BATCH)
    with torch.no_grad():
        cache = policy.encode_goal(obs)

        def step():
            return policy(obs, hidden, prev, masks, goal_cache=cache)

        benchmark.pedantic(step, rounds=5, iterations=1, warmup_rounds=1)
    _rate(benchmark, BATCH)


@pytest.mark.parametrize("name,variant", AGENTS, ids=[f"{n}:{v}" for n, v in AGENTS])
def test_training_forward_backward_b32(benchmark, name, variant):
    policy, obs = _setup(name, variant)
    policy.train()
    seq = {k: v[None] for k, v in obs.items()}  # (T=1, B=32)
    hidden = policy.initial_hidden(BATCH)
    prev, masks = torch.ones(1, BATCH).long(), torch.ones(1, BATCH)
    actions = torch.zeros(1, BATCH).long()

    def update():
        policy.zero_grad(set_to_none=True)
        logp, entropy, value = policy.evaluate_actions(seq, hidden, prev, masks, actions)
        (logp.mean() + 0.5 * value.pow(2).mean() - 0.01 * entropy.mean()).backward()

    benchmark.pedantic(update, rounds=3, iterations=1, warmup_rounds=1)
    _rate(benchmark, BATCH)


def _textures(n, offset):
    out = []
    for i in range(n):
        noise = rng("bench-texture", i).random((SIZE + 16, SIZE + 16, 3)).astype(np.float32)
        img = cv2.normalize(cv2.GaussianBlur(noise, (0, 0), 2), None, 0, 255, cv2.NORM_MINMAX)
        out.append(img.astype(np.uint8)[offset : offset + SIZE, offset : offset + SIZE])
    return torch.from_numpy(np.stack(out))


@pytest.mark.parametrize("matcher_cls", [OpenCVSIFTMatcher, TorchSIFTMatcher])
def test_matcher_throughput_b32(benchmark, matcher_cls):
    matcher = matcher_cls()
    obs, goal = _textures(BATCH, 0), _textures(BATCH, 8)
    benchmark.pedantic(matcher.match, args=(obs, goal), rounds=3, iterations=1, warmup_rounds=1)
    _rate(benchmark, BATCH)


MODES = ("fp32", "bf16", "channels-last", "bf16+channels-last")


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ["ef", "mf", "baseline"])
def test_bc_step_by_compute_mode_b128_64px(benchmark, name, mode):
    """The mini profile's BC step (batch 128, 64 px, Adam) in each compute mode of
    ``baselines/compute.py`` (compare a mode's ``samples_per_s`` with fp32's)."""
    import torch.nn.functional as F

    from baselines.compute import clipped_step, resolve

    batch, space = 128, nav_observation_space(64)
    torch.manual_seed(0)
    policy = build(name, "default", space, gymnasium.spaces.Discrete(4), memory="none")
    setting = resolve(
        "cpu", "bf16" if "bf16" in mode else "fp32", channels_last="channels-last" in mode
    )
    setting.prepare(policy.train())
    optimizer = torch.optim.Adam(policy.parameters(), lr=5e-4)
    obs = {k: v[None] for k, v in sample_observation(space, batch, "bench-bc", name).items()}
    labels = torch.zeros(1, batch, dtype=torch.long)
    masks = torch.ones(1, batch)

    def step():
        with setting.autocast():
            logits, _, _ = policy.sequence_forward(obs, policy.initial_hidden(batch), labels, masks)
        optimizer.zero_grad(set_to_none=True)
        clipped_step(policy, optimizer, F.cross_entropy(logits.float()[0], labels[0]), 1.0)

    benchmark.pedantic(step, rounds=3, iterations=1, warmup_rounds=1)
    _rate(benchmark, batch)
