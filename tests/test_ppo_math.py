"""PPO arithmetic against hand-computed numbers."""

from __future__ import annotations

import pytest
import torch

from baselines.trainers import ppo_math as pm


def col(*xs):
    return torch.tensor(xs, dtype=torch.float64).unsqueeze(1)  # (T, 1)


def test_returns_bootstrap_and_episode_cut():
    rewards = col(1.0, 2.0, 3.0)
    # step 2 starts a new episode: nothing flows from step 2 back into step 1
    masks = col(1.0, 1.0, 0.0)
    out = pm.discounted_returns(rewards, masks, torch.tensor([10.0]), torch.tensor([1.0]), 0.5)
    assert out.squeeze(1).tolist() == [1 + 0.5 * 2, 2.0, 3 + 0.5 * 10]


def test_gae_equals_returns_when_tau_is_one():
    g = torch.Generator().manual_seed(0)
    rewards = torch.rand(7, 3, generator=g, dtype=torch.float64)
    values = torch.rand(7, 3, generator=g, dtype=torch.float64)
    masks = (torch.rand(7, 3, generator=g) > 0.3).double()
    nv, nm = torch.rand(3, dtype=torch.float64), torch.ones(3, dtype=torch.float64)
    returns, adv = pm.gae(rewards, values, masks, nv, nm, gamma=0.9, tau=1.0)
    expected = pm.discounted_returns(rewards, masks, nv, nm, gamma=0.9)
    torch.testing.assert_close(returns, expected)
    torch.testing.assert_close(adv, expected - values)


def test_gae_hand_computed():
    rewards, values = col(1.0, 0.0), col(0.5, 0.25)
    masks = col(1.0, 1.0)
    returns, adv = pm.gae(
        rewards, values, masks, torch.tensor([1.0]), torch.tensor([1.0]), gamma=0.5, tau=0.5
    )
    d1 = 0.0 + 0.5 * 1.0 - 0.25  # 0.25
    d0 = 1.0 + 0.5 * 0.25 - 0.5  # 0.625
    assert adv.squeeze(1).tolist() == pytest.approx([d0 + 0.25 * d1, d1])
    assert returns.squeeze(1).tolist() == pytest.approx([d0 + 0.25 * d1 + 0.5, d1 + 0.25])
    # a done after the last step cuts the bootstrap
    _, adv_cut = pm.gae(
        rewards, values, masks, torch.tensor([1.0]), torch.tensor([0.0]), gamma=0.5, tau=0.5
    )
    assert adv_cut[1].item() == pytest.approx(-0.25)


def test_ppo_losses_clip_and_signs():
    adv = torch.tensor([1.0, -1.0])
    old = torch.zeros(2)
    big = torch.log(torch.tensor([2.0, 2.0]))  # ratio 2: clipped to 1.2
    z = torch.zeros(2)
    out = pm.ppo_losses(big, old, adv, z, z, z, z, 0.2, 0.5, 0.01)
    # min(2*1, 1.2*1) = 1.2 ; min(2*-1, 1.2*-1) = -2  -> mean 0.4*-1... -(1.2-2)/2 = 0.4
    assert out.policy.item() == pytest.approx(0.4)
    assert out.clip_fraction.item() == 1.0 and out.value.item() == 0.0
    same = pm.ppo_losses(old, old, adv, z, z, z, z, 0.2, 0.5, 0.01)
    assert same.policy.item() == pytest.approx(0.0) and same.approx_kl.item() == 0.0


def test_value_loss_clipping_and_total():
    values, old_values, returns = torch.tensor([2.0]), torch.tensor([0.0]), torch.tensor([0.0])
    z, ent = torch.zeros(1), torch.tensor([0.5])
    clipped = pm.ppo_losses(z, z, z, values, old_values, returns, ent, 0.2, 0.5, 0.01)
    assert clipped.value.item() == pytest.approx(0.5 * 4.0)  # max(4, 0.04)
    assert clipped.total.item() == pytest.approx(0.5 * 2.0 - 0.01 * 0.5)
    plain = pm.ppo_losses(
        z, z, z, torch.tensor([0.1]), old_values, returns, ent, 0.2, 0.5, 0.0, clip_value=False
    )
    assert plain.value.item() == pytest.approx(0.5 * 0.01)


def test_minibatches_partition_envs():
    parts = pm.minibatch_env_indices(6, 2, torch.Generator().manual_seed(1))
    assert sorted(torch.cat(parts).tolist()) == list(range(6)) and len(parts) == 2
    with pytest.raises(ValueError, match="num_envs"):
        pm.minibatch_env_indices(1, 2, torch.Generator())


def test_normalize_advantages():
    out = pm.normalize_advantages(torch.tensor([1.0, 2.0, 3.0]))
    assert out.mean().abs().item() < 1e-6 and out.std().item() == pytest.approx(1.0, abs=1e-4)
