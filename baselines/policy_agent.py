"""Learned policies behind the evaluation ``Agent`` protocol (``reset`` / ``act``).

The evaluator talks to every agent the same way (see ``baselines/reference.py``). This
adapter keeps the recurrent state, the previous action and the goal cache of one
episode, so that a trained policy is evaluated exactly as it acts in a rollout: the goal
is encoded once per episode. Greedy by default (the suite's documented evaluation
protocol); ``deterministic=False`` samples (at ``temperature``) from a generator seeded
per episode. A policy trained with class-weighted cross-entropy (``il.class_weighting``)
overstates the rare actions by their weights (the weighted loss is minimised by
p(a|x) proportional to w_a p(a|x)); ``logit_offset = -log w`` undoes that at decoding
(``eval.undo_class_weighting``; the logit adjustment of Menon et al., ICLR 2021). Where the
task's ``info`` carries an ``action_mask`` (rearrange: the decisions that can change the
scene), the agent chooses only among the allowed actions. It computes as the run's
``train.precision`` / ``channels_last`` / ``compile`` say (``baselines/compute.py``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from baselines import checkpoint as ckpt
from baselines.compute import Compute
from baselines.compute import resolve as resolve_compute
from baselines.compute import settings as compute_settings
from benchmark.core.registry import load_builtins, resolve_agent
from benchmark.core.seeding import stable_seed


def obs_to_tensors(obs: dict[str, np.ndarray], device: torch.device) -> dict[str, torch.Tensor]:
    """A (possibly batched) numpy observation dict -> uint8 tensors on ``device``."""
    return {k: torch.as_tensor(np.asarray(v)).to(device) for k, v in obs.items()}


def masked_logits(logits: torch.Tensor, mask: np.ndarray | None) -> torch.Tensor:
    """``logits`` with the actions a task's ``action_mask`` forbids set to -inf."""
    if mask is None:
        return logits
    allowed = torch.as_tensor(np.asarray(mask, dtype=bool), device=logits.device)
    if allowed.shape[-1] != logits.shape[-1] or not allowed.any():
        raise ValueError(
            f"action_mask of shape {tuple(allowed.shape)} allows nothing or does "
            f"not match {logits.shape[-1]} actions"
        )
    return logits.masked_fill(~allowed, float("-inf"))


class BatchPolicyAgent:
    """A :class:`baselines.policy.Policy` acting in ``slots`` episodes at once, one batched
    policy call per step (envs stepped in lockstep: ``baselines/trainers/recorders.py``;
    :class:`PolicyAgent` is its one-slot form). Each slot keeps its recurrent state, its
    previous action, its goal cache (encoded at the episode's first step) and a sampling
    generator seeded per episode; ``act`` takes the slots that are running."""

    def __init__(
        self,
        policy: torch.nn.Module,
        slots: int,
        deterministic: bool = True,
        seed: int = 0,
        temperature: float = 1.0,
        logit_offset=None,
        compute: Compute | None = None,
    ):
        if not temperature > 0:
            raise ValueError(f"temperature must be > 0, got {temperature}")
        self.policy = policy.eval()
        self.compute = compute or Compute(policy.device)
        self.deterministic, self.temperature, self.seed = deterministic, float(temperature), seed
        self.offset = None
        if logit_offset is not None:
            self.offset = torch.as_tensor(logit_offset, dtype=torch.float32, device=policy.device)
            if self.offset.shape != (policy.num_actions,):
                raise ValueError(
                    f"logit_offset has shape {tuple(self.offset.shape)}, the policy "
                    f"{policy.num_actions} actions"
                )
        dev = policy.device
        self._hidden = policy.initial_hidden(slots)
        self._prev = torch.zeros(slots, dtype=torch.long, device=dev)
        self._mask = torch.zeros(slots, device=dev)
        self._goal: tuple | None = None
        self._gens = [torch.Generator() for _ in range(slots)]

    def reset(self, slot: int, seed: int) -> None:
        self._hidden[:, slot] = 0
        self._prev[slot], self._mask[slot] = 0, 0
        self._gens[slot].manual_seed(stable_seed("policy-agent", self.seed, seed))

    @torch.no_grad()
    def act(self, slots: list[int], obs: list[dict], infos: list[dict]) -> list[int]:
        dev = self.policy.device
        idx = torch.as_tensor(slots, dtype=torch.long, device=dev)
        batch = {
            k: torch.as_tensor(np.stack([np.asarray(o[k]) for o in obs])).to(dev) for k in obs[0]
        }
        goal = None if self._goal is None else tuple(g[idx] for g in self._goal)
        with self.compute.autocast():
            out = self.policy(batch, self._hidden[:, idx], self._prev[idx], self._mask[idx], goal)
        if self._goal is None:  # every slot starts an episode at the first call
            self._goal = tuple(g.new_zeros((len(self._gens), *g.shape[1:])) for g in out.goal_cache)
        for full, new in zip(self._goal, out.goal_cache, strict=True):
            full[idx] = new.to(full.dtype)
        self._hidden[:, idx] = out.hidden.to(self._hidden.dtype)
        logits = out.logits.float()
        logits = logits if self.offset is None else logits + self.offset
        actions = []
        for j, slot in enumerate(slots):
            row = masked_logits(logits[j : j + 1], infos[j].get("action_mask"))
            if self.deterministic:
                actions.append(int(row.argmax(-1).item()))
            else:
                probs = torch.softmax(row.float().cpu() / self.temperature, -1)
                actions.append(int(torch.multinomial(probs, 1, generator=self._gens[slot]).item()))
        self._prev[idx] = torch.as_tensor(actions, dtype=torch.long, device=dev)
        self._mask[idx] = 1.0
        return actions

    def executed(self, slot: int, action: int) -> None:
        """The action really executed in ``slot`` (DAgger mixes in the oracle)."""
        self._prev[slot] = int(action)


class PolicyAgent(BatchPolicyAgent):
    """A policy behind the evaluator's ``Agent`` protocol (``reset(env, seed)`` / ``act``):
    one episode at a time, exactly as it acts in a rollout (the goal encoded once per
    episode)."""

    def __init__(
        self,
        policy: torch.nn.Module,
        deterministic: bool = True,
        seed: int = 0,
        temperature: float = 1.0,
        logit_offset=None,
        compute: Compute | None = None,
    ):
        super().__init__(policy, 1, deterministic, seed, temperature, logit_offset, compute)

    def reset(self, env: Any, seed: int) -> None:  # type: ignore[override]
        super().reset(0, seed)

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> int:  # type: ignore[override]
        return super().act([0], [obs], [info])[0]

    def executed(self, action: int) -> None:  # type: ignore[override]
        """Tell the agent which action was really executed (DAgger mixes in the oracle)."""
        super().executed(0, action)


def decoding(cfg: Any) -> dict[str, Any]:
    """How a run config's learned agent picks actions: :func:`load_agent`'s keywords."""
    return {
        "deterministic": cfg.eval.deterministic,
        "temperature": cfg.eval.temperature,
        "undo_class_weighting": cfg.eval.undo_class_weighting,
        "compute": compute_settings(cfg),
    }


def class_weight_offset(weights) -> list[float] | None:
    """``-log w`` for class weights ``w`` (None when the policy was trained unweighted)."""
    if weights is None:
        return None
    return [-float(np.log(w)) for w in weights]


def load_agent(
    path: str | Path,
    deterministic: bool = True,
    seed: int = 0,
    temperature: float = 1.0,
    undo_class_weighting: bool = False,
    compute: dict[str, Any] | None = None,
) -> PolicyAgent:
    """Rebuild the policy recorded in a checkpoint (picklable factory for eval workers).
    ``undo_class_weighting`` applies the checkpoint's ``class_weights`` offset, if any."""
    from baselines.agents import build

    load_builtins()
    path = Path(path)
    payload = ckpt.load(path)
    spec, variant = resolve_agent(payload["config"]["agent"])
    obs_space, action_space = payload["spaces"]  # gymnasium spaces pickle
    policy = build(spec.name, variant, obs_space, action_space, **payload.get("build_kwargs", {}))
    ckpt.load_policy_state(policy, payload["policy"], path)
    offset = class_weight_offset(payload.get("class_weights")) if undo_class_weighting else None
    return agent_in(policy, compute, deterministic, seed, temperature, offset)


def agent_in(policy, compute, deterministic, seed, temperature, offset) -> PolicyAgent:
    """A :class:`PolicyAgent` of ``policy`` computing as ``compute`` says (the keywords of
    :func:`baselines.compute.resolve`; None: fp32), resolved on the policy's device."""
    setting = resolve_compute(policy.device, **(compute or {}))
    return PolicyAgent(
        setting.prepare(policy),
        deterministic=deterministic,
        seed=seed,
        temperature=temperature,
        logit_offset=offset,
        compute=setting,
    )
