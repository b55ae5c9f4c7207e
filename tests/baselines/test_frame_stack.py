"""The frame stack (``policy.frame_stack``, baselines/policy.py): a memoryless head that sees its
last k views. A rollout's stack (carried in the goal cache) equals the stack imitation
trains on (``imitation._batch``); an episode start forgets the previous episode; the
families and trainers that do not take a stack refuse it."""

from __future__ import annotations

import gymnasium
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.agents import build, nav_observation_space, sample_observation
from baselines.policy_agent import BatchPolicyAgent
from baselines.trainers import demos as demo_io
from baselines.trainers import imitation
from benchmark.core import config as c

SPACE = nav_observation_space(32)


def _policy(frames: int = 3, seed: int = 0):
    torch.manual_seed(seed)
    return build(
        "ef",
        "default",
        SPACE,
        gymnasium.spaces.Discrete(4),
        frames=frames,
        memory="none",
        prev_action=False,
        device="cpu",
    ).eval()


def _step(policy, obs, i, masks, cache=None):
    """One step of a batch of 2 from frame ``i`` of (T, B) ``obs``."""
    step = {n: v[i] for n, v in obs.items()}
    return policy(step, policy.initial_hidden(2), torch.zeros(2).long(), masks, cache)


def _episodes(t: int, b: int, starts: list[tuple[int, int]]):
    """(T, B) random observations and masks with episode starts at t=0 and at ``starts``."""
    frames = [sample_observation(SPACE, b, "fs", i) for i in range(t)]
    obs = {k: torch.stack([f[k] for f in frames]) for k in SPACE}
    masks = torch.ones(t, b)
    masks[0] = 0
    for step, env in starts:
        masks[step, env] = 0
    for step in range(1, t):  # the goal is fixed within an episode
        keep = masks[step] != 0
        obs["imagegoal"][step, keep] = obs["imagegoal"][step - 1, keep]
    return obs, masks


def _stacked(rgb, masks, k):
    """Each step's last k views of its episode, oldest first, by the definition."""
    t, b = masks.shape
    out = torch.empty(t, b, k, *rgb.shape[2:], dtype=rgb.dtype)
    for env in range(b):
        start = 0
        for step in range(t):
            start = step if masks[step, env] == 0 else start
            for j in range(k):
                out[step, env, j] = rgb[max(step - (k - 1 - j), start), env]
    return out


@settings(max_examples=8, deadline=None)
@given(
    k=st.integers(2, 4),
    t=st.integers(1, 7),
    starts=st.lists(st.tuples(st.integers(1, 6), st.integers(0, 1)), max_size=3),
)
def test_a_rollouts_stack_is_the_stack_it_trains_on(k, t, starts):
    policy = _policy(k)
    obs, masks = _episodes(t, 2, [(s, e) for s, e in starts if s < t])
    cache, steps = None, []
    with torch.no_grad():
        for i in range(t):
            out = _step(policy, obs, i, masks[i], cache)
            cache = out.goal_cache
            steps.append(out.logits)
        seq, _, _ = policy.sequence_forward(
            {"rgb": _stacked(obs["rgb"], masks, k), "imagegoal": obs["imagegoal"]},
            policy.initial_hidden(2),
            torch.zeros(t, 2).long(),
            masks,
        )
    assert cache[-1].shape == (2, k - 1, 32, 32, 3) and cache[-1].dtype == torch.uint8
    torch.testing.assert_close(seq, torch.stack(steps), atol=1e-5, rtol=1e-4)


def test_an_episode_start_forgets_the_previous_views():
    policy = _policy(3)
    obs, _ = _episodes(3, 2, [])
    with torch.no_grad():
        fresh = _step(policy, obs, 0, torch.zeros(2))
        seen = _step(
            policy, obs, 1, torch.ones(2), _step(policy, obs, 2, torch.zeros(2)).goal_cache
        )
        again = _step(policy, obs, 0, torch.zeros(2), seen.goal_cache)
    torch.testing.assert_close(again.logits, fresh.logits)
    assert torch.equal(again.goal_cache[-1], fresh.goal_cache[-1])


def test_the_stack_changes_what_the_policy_computes():
    """The older views reach the logits (a stack of k is not the current view k times)."""
    policy = _policy(2)
    obs, _ = _episodes(2, 2, [])
    with torch.no_grad():
        first = _step(policy, obs, 0, torch.zeros(2))
        moved = _step(policy, obs, 1, torch.ones(2), first.goal_cache)
        alone = _step(policy, obs, 1, torch.zeros(2))
    assert not torch.allclose(moved.logits, alone.logits)


def test_bc_batches_stack_within_each_episode():
    n = 12  # three episodes of 4 frames; each frame's pixels hold its index
    rgb = torch.arange(n, dtype=torch.uint8)[:, None, None, None].expand(n, 32, 32, 3).contiguous()
    action = torch.zeros(n, dtype=torch.long)
    starts, lengths = torch.arange(0, n, 4), torch.full((3,), 4, dtype=torch.long)
    data = demo_io.DemoTensors(rgb, rgb.clone(), action, action.clone(), starts, lengths)
    chunks = imitation._chunks(data, torch.arange(3).numpy(), 2)
    obs, *_ = imitation._batch(data, chunks, 2, torch.device("cpu"), frames=3)
    assert obs["rgb"].shape == (2, 6, 3, 32, 32, 3)
    got = obs["rgb"][..., 0, 0, 0].permute(1, 0, 2).reshape(-1, 3).tolist()
    want = [[s + max(f - 2, 0), s + max(f - 1, 0), s + f] for s in (0, 4, 8) for f in range(4)]
    assert got == want


def test_a_frame_stacked_fit_learns_and_keeps_its_stack():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(1)
    n = 64
    rgb = torch.randint(0, 256, (n, 32, 32, 3), generator=g, dtype=torch.uint8)
    action = torch.randint(0, 4, (n,), generator=g)
    starts, lengths = torch.arange(0, n, 8), torch.full((8,), 8)
    data = demo_io.DemoTensors(rgb, rgb.clone(), action, action.clone(), starts, lengths)
    policy = _policy(3).train()
    il = c.ImitationConfig(lr=1e-3, batch_episodes=4, bptt=4)  # the stack is the policy's
    row = imitation.fit(policy, data, il, seed=0, epochs=2, progress=False)
    assert row["frames"] > 0 and 0 <= row["best_val_acc"] <= 1
    agent = BatchPolicyAgent(policy, 2)
    samples = [sample_observation(SPACE, 1, "a", i) for i in range(2)]
    obs = [{k: v[0].numpy() for k, v in sample.items()} for sample in samples]
    for slot in (0, 1):
        agent.reset(slot, slot)
    assert all(0 <= a < 4 for a in agent.act([0, 1], obs, [{}, {}]))
    assert agent._goal[-1].shape == (2, 2, 32, 32, 3)


@pytest.mark.parametrize("family", ["baseline", "mf", "sf"])
def test_other_families_refuse_a_stack(family):
    with pytest.raises(ValueError, match=f"built for ef only, not agent '{family}'"):
        build(family, "default", SPACE, gymnasium.spaces.Discrete(4), frames=2, device="cpu")


def test_a_policy_with_a_stack_refuses_unstacked_training_frames():
    obs, masks = _episodes(2, 2, [])
    with pytest.raises(ValueError, match="stack of 3 frames trains on rgb shaped"):
        _policy(3).sequence_forward(obs, torch.zeros(2, 2, 128), torch.zeros(2, 2).long(), masks)
