"""The shared actor-critic over every learned agent: shapes, gradients, goal caching."""

from __future__ import annotations

import gymnasium
import pytest
import torch

from baselines.agents import VARIANTS, build, nav_observation_space, sample_observation

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out

ACTIONS = gymnasium.spaces.Discrete(4)
ALL_VARIANTS = [(n, v) for n, vs in VARIANTS.items() for v in vs]
FAMILIES = list(VARIANTS)
SPACES = [(64, 1), (64, 4), (128, 1), (128, 4)]


def _policy(name, variant, size=64, views=1, **kw):
    torch.manual_seed(0)
    return build(name, variant, nav_observation_space(size, views), ACTIONS, device="cpu", **kw)


def _check_step(policy, space, batch):
    obs = sample_observation(space, batch, "shape")
    out = policy(obs, policy.initial_hidden(batch), torch.zeros(batch).long(), torch.zeros(batch))
    assert out.logits.shape == (batch, 4)
    assert out.value.shape == (batch,)
    assert out.hidden.shape == (2, batch, 128)
    assert all(t.shape[0] == batch for t in out.goal_cache)
    actions, logp, value, _, _ = policy.act(
        obs, out.hidden, torch.ones(batch).long(), torch.ones(batch), goal_cache=out.goal_cache
    )
    assert actions.shape == logp.shape == value.shape == (batch,)
    assert ((actions >= 0) & (actions < 4)).all()


@pytest.mark.parametrize("size,views", SPACES)
@pytest.mark.parametrize("name", FAMILIES)
def test_every_agent_on_every_nav_space(name, size, views):
    policy = _policy(name, "default", size, views).eval()
    with torch.no_grad():
        _check_step(policy, nav_observation_space(size, views), batch=2)


@pytest.mark.parametrize("name,variant", [nv for nv in ALL_VARIANTS if nv[1] != "default"])
def test_every_variant_steps(name, variant):
    policy = _policy(name, variant, 64, 1).eval()
    with torch.no_grad():
        _check_step(policy, nav_observation_space(64, 1), batch=2)


@pytest.mark.slow
@pytest.mark.parametrize("size,views", SPACES)
@pytest.mark.parametrize("name,variant", ALL_VARIANTS)
def test_every_variant_on_every_nav_space(name, variant, size, views):
    policy = _policy(name, variant, size, views).eval()
    with torch.no_grad():
        _check_step(policy, nav_observation_space(size, views), batch=2)


def _rollout(batch=2, steps=3, size=64, views=1, seed="roll"):
    space = nav_observation_space(size, views)
    obs = sample_observation(space, steps * batch, seed)
    obs = {k: v.reshape(steps, batch, *v.shape[1:]) for k, v in obs.items()}
    masks = torch.ones(steps, batch)
    masks[0] = 0
    masks[2, 1] = 0  # env 1 starts a new episode (a new goal) at step 2
    obs["imagegoal"][1] = obs["imagegoal"][0]  # goals fixed within episodes ...
    obs["imagegoal"][2, 0] = obs["imagegoal"][0, 0]  # ... env 0 keeps its goal
    prev = torch.tensor([[0, 0], [1, 2], [3, 1]])
    return obs, masks, prev


@pytest.mark.parametrize("name,variant", ALL_VARIANTS)
def test_gradient_reaches_every_parameter(name, variant):
    policy = _policy(name, variant).train()
    obs, masks, prev = _rollout()
    actions = torch.tensor([[1, 2], [3, 1], [0, 1]])
    logp, entropy, value = policy.evaluate_actions(
        obs, policy.initial_hidden(2), prev, masks, actions
    )
    assert logp.shape == entropy.shape == value.shape == (3, 2)
    (logp.sum() + value.sum() + entropy.sum()).backward()
    missing = [
        n for n, p in policy.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0
    ]
    assert not missing


@pytest.mark.parametrize(
    "name,variant", [(n, "default") for n in FAMILIES] + [("mf", "attention"), ("ef", "stack3d")]
)
@pytest.mark.parametrize("views", [1, 4])
def test_cached_goal_equals_uncached_over_a_batched_rollout(name, variant, views):
    policy = _policy(name, variant, 64, views).eval()
    obs, masks, prev = _rollout(views=views, seed=("cache", views))
    h_a = h_b = policy.initial_hidden(2)
    cache = None
    with torch.no_grad():
        for t in range(3):
            step = {k: v[t] for k, v in obs.items()}
            a = policy(step, h_a, prev[t], masks[t], goal_cache=cache)
            b = policy(step, h_b, prev[t], masks[t], goal_cache=None)
            cache, h_a, h_b = a.goal_cache, a.hidden, b.hidden
            assert torch.allclose(a.logits, b.logits, atol=1e-5)
            assert torch.allclose(a.value, b.value, atol=1e-5)
        # the sequence path (PPO's evaluate_actions) equals the step-by-step rollout
        logits, _, hidden = policy.sequence_forward(obs, policy.initial_hidden(2), prev, masks)
    assert torch.allclose(logits[-1], a.logits, atol=1e-5)
    assert torch.allclose(hidden, a.hidden, atol=1e-5)


def test_goal_cache_is_refreshed_only_at_episode_starts():
    policy = _policy("baseline", "default").eval()
    obs, _, _ = _rollout()
    first = {k: v[0] for k, v in obs.items()}
    with torch.no_grad():
        cache = policy.encode_goal(first)
        other = dict(first, imagegoal=first["imagegoal"].flip(0))
        kept = policy.refresh_goal_cache(other, torch.ones(2), cache)
        mixed = policy.refresh_goal_cache(other, torch.tensor([1.0, 0.0]), cache)
    assert kept is cache
    assert torch.equal(mixed[0][0], cache[0][0])
    assert torch.allclose(mixed[0][1], cache[0][0], atol=1e-5)


def test_episode_start_resets_memory_and_previous_action():
    policy = _policy("ef", "default").eval()
    obs = sample_observation(nav_observation_space(64), 2, "reset")
    noisy = torch.randn(2, 2, 128)
    with torch.no_grad():
        a = policy(obs, noisy, torch.tensor([3, 2]), torch.zeros(2))
        b = policy(obs, policy.initial_hidden(2), torch.tensor([0, 0]), torch.zeros(2))
    assert torch.allclose(a.logits, b.logits) and torch.allclose(a.hidden, b.hidden)


def test_action_space_size_and_dropping_the_previous_action():
    space = nav_observation_space(64)
    policy = build("ef", "default", space, gymnasium.spaces.Discrete(7), device="cpu")
    assert policy.actor.out_features == 7
    assert policy.prev_action_embedding.num_embeddings == 8
    blind_to_action = build("ef", "default", space, ACTIONS, device="cpu", prev_action=False)
    assert blind_to_action.prev_action_embedding is None
    assert blind_to_action.rnn.input_size == 128
    with torch.no_grad():
        _check_step(blind_to_action.eval(), space, batch=1)


def test_deterministic_act_is_argmax():
    policy = _policy("tied", "default").eval()
    obs = sample_observation(nav_observation_space(64), 3, "argmax")
    h, prev, m = policy.initial_hidden(3), torch.zeros(3).long(), torch.zeros(3)
    actions, *_ = policy.act(obs, h, prev, m, deterministic=True)
    with torch.no_grad():
        assert torch.equal(actions, policy(obs, h, prev, m).logits.argmax(-1))


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("name", FAMILIES)
def test_agents_run_on_cuda_and_match_cpu(name):
    variant = "torch" if name == "sf" else "default"
    cpu = _policy(name, variant).eval()
    gpu = _policy(name, variant, device="cuda").eval()
    assert gpu.device.type == "cuda"
    obs = sample_observation(nav_observation_space(64), 2, "gpu")
    h, prev, m = cpu.initial_hidden(2), torch.zeros(2).long(), torch.zeros(2)
    with torch.no_grad():
        a, b = cpu(obs, h, prev, m), gpu(obs, h, prev, m)
    tol = 1e-2 if name == "sf" else 1e-3  # SIFT keypoints may differ slightly across devices
    assert torch.allclose(a.logits, b.logits.cpu(), atol=tol)


@pytest.mark.parametrize("name", FAMILIES)
def test_sequence_goal_cache_encodes_each_episode_once(name, monkeypatch):
    policy = _policy(name, "default").eval()
    obs, masks, _ = _rollout()
    goals = obs["imagegoal"].flatten(0, 1)
    with torch.no_grad():
        full = policy.fusion.encode_goal(goals)
        seen = []
        encode = policy.fusion.encode_goal
        monkeypatch.setattr(
            policy.fusion, "encode_goal", lambda g: seen.append(len(g)) or encode(g)
        )
        cached = policy.sequence_goal_cache(goals, masks)
    assert seen == [3]  # two episode starts at t=0 and env 1's new episode at t=2
    for a, b in zip(cached, full, strict=True):
        assert a.shape == b.shape
        assert torch.allclose(a.float(), b.float(), atol=1e-5)
