"""PPO's arithmetic as pure functions: returns, GAE, and the clipped losses.

Kept out of the trainer loop (CleanRL inlines them; habitat-lab buries them in its
rollout storage) so each is unit-tested on hand-computed numbers. Tensors are time-major,
``(T, N)`` for T steps of N environments. ``masks[t]`` is 0 when step t *starts* a new
episode (habitat's convention), so the bootstrap from t+1 into t is cut by
``masks[t + 1]`` and, for the last step, by ``next_mask``.
"""

from __future__ import annotations

from typing import NamedTuple

import torch


def discounted_returns(
    rewards: torch.Tensor,
    masks: torch.Tensor,
    next_value: torch.Tensor,
    next_mask: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """Monte-Carlo returns bootstrapped from ``next_value`` at the end of the rollout.

    ``R_t = r_t + gamma * m_{t+1} * R_{t+1}``, with ``R_T = V(s_T)`` and ``m_T = next_mask``.
    """
    T = rewards.shape[0]
    returns = torch.empty_like(rewards)
    running, running_mask = next_value, next_mask
    for t in reversed(range(T)):
        running = rewards[t] + gamma * running_mask * running
        returns[t] = running
        running_mask = masks[t]
    return returns


def gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    masks: torch.Tensor,
    next_value: torch.Tensor,
    next_mask: torch.Tensor,
    gamma: float,
    tau: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation (Schulman et al. 2016). Returns (returns, advantages).

    ``delta_t = r_t + gamma * m_{t+1} V_{t+1} - V_t``;
    ``A_t = delta_t + gamma * tau * m_{t+1} A_{t+1}``; returns = A + V.
    """
    T = rewards.shape[0]
    advantages = torch.empty_like(rewards)
    last_adv = torch.zeros_like(next_value)
    following_value, following_mask = next_value, next_mask
    for t in reversed(range(T)):
        delta = rewards[t] + gamma * following_mask * following_value - values[t]
        last_adv = delta + gamma * tau * following_mask * last_adv
        advantages[t] = last_adv
        following_value, following_mask = values[t], masks[t]
    return advantages + values, advantages


def normalize_advantages(adv: torch.Tensor, eps: float = 1e-5) -> torch.Tensor:
    """Zero-mean, unit-variance advantages (habitat's PPO does this per update)."""
    return (adv - adv.mean()) / (adv.std() + eps)


class PPOLosses(NamedTuple):
    total: torch.Tensor
    policy: torch.Tensor
    value: torch.Tensor
    entropy: torch.Tensor
    clip_fraction: torch.Tensor
    approx_kl: torch.Tensor


def ppo_losses(
    log_probs: torch.Tensor,
    old_log_probs: torch.Tensor,
    advantages: torch.Tensor,
    values: torch.Tensor,
    old_values: torch.Tensor,
    returns: torch.Tensor,
    entropy: torch.Tensor,
    clip_param: float,
    value_loss_coef: float,
    entropy_coef: float,
    clip_value: bool = True,
) -> PPOLosses:
    """The clipped surrogate objective, (clipped) value loss and entropy bonus.

    As habitat-lab's PPO (which FGPrompt and ZER train with): the value loss is
    ``0.5 * max((V - R)^2, (V_clip - R)^2)`` with ``V_clip = V_old + clip(V - V_old, +-c)``,
    and ``total = value_coef * value + policy - entropy_coef * entropy``.
    """
    ratio = torch.exp(log_probs - old_log_probs)
    surr1 = ratio * advantages
    surr2 = torch.clamp(ratio, 1.0 - clip_param, 1.0 + clip_param) * advantages
    policy = -torch.min(surr1, surr2).mean()
    if clip_value:
        clipped = old_values + (values - old_values).clamp(-clip_param, clip_param)
        value = 0.5 * torch.max((values - returns).pow(2), (clipped - returns).pow(2)).mean()
    else:
        value = 0.5 * (returns - values).pow(2).mean()
    ent = entropy.mean()
    total = value * value_loss_coef + policy - ent * entropy_coef
    with torch.no_grad():
        clip_fraction = ((ratio - 1.0).abs() > clip_param).float().mean()
        approx_kl = ((ratio - 1.0) - (log_probs - old_log_probs)).mean()
    return PPOLosses(total, policy, value, ent, clip_fraction, approx_kl)


def minibatch_env_indices(
    num_envs: int, num_mini_batch: int, generator: torch.Generator
) -> list[torch.Tensor]:
    """Split environments (not steps: the GRU needs whole sequences) into mini-batches."""
    if num_mini_batch < 1 or num_envs < num_mini_batch:
        raise ValueError(
            f"PPO needs num_envs ({num_envs}) >= num_mini_batch ({num_mini_batch}) >= 1"
        )
    perm = torch.randperm(num_envs, generator=generator)
    return list(perm.chunk(num_mini_batch))
