"""The recurrent actor-critic shared by all learned agents; only its fusion block differs.

Released NavNet layout (docs/reference.md §1): [fused visual features, previous-action embedding
(32)] -> 2-layer GRU (hidden 128) -> a linear actor over ``action_space.n`` actions and a
linear critic. As in habitat, the previous action is embedded as ``(a + 1) * mask`` (index 0
at an episode start) and the GRU state is multiplied by the mask, so an episode start
forgets the previous episode. Initialisation follows habitat-baselines: orthogonal GRU
weights and zero biases, actor orthogonal with gain 0.01, critic orthogonal with gain 1.

The goal is fixed within an episode: :meth:`Policy.forward` takes and returns a goal cache
and re-encodes the goal only for the batch entries whose mask is 0 (a new episode), so a
batched rollout encodes each goal once. Results equal the uncached ones up to float
round-off when the policy is in eval mode (in train mode the goal normaliser's running
statistics move on every encoding, so cached and uncached calls see different statistics).

A frame stack (``fusion.frames`` = k > 1, early fusion only) gives a memoryless head a short
memory: each step sees its last k views, oldest first, as 3k channels. In a rollout the
k - 1 previous views ride at the end of the goal cache (so every caller that carries the
cache carries them; an episode start fills them with its first view); in training
:meth:`sequence_forward` takes them already stacked, ``rgb`` (T, B, k, [V,] H, W, 3).

PPO's losses live in the trainer; :meth:`Policy.evaluate_actions` provides what they need.

Example:
    >>> from baselines.agents import build, nav_observation_space
    >>> import gymnasium
    >>> space = nav_observation_space(64)
    >>> policy = build("ef", "default", space, gymnasium.spaces.Discrete(4)).eval()
    >>> obs = {k: torch.zeros(2, *s.shape, dtype=torch.uint8) for k, s in space.items()}
    >>> out = policy(obs, policy.initial_hidden(2), torch.zeros(2).long(), torch.zeros(2))
    >>> out.logits.shape, out.value.shape, out.hidden.shape
    (torch.Size([2, 4]), torch.Size([2]), torch.Size([2, 2, 128]))
"""

from __future__ import annotations

from itertools import pairwise
from typing import NamedTuple

import torch
from torch import Tensor, nn
from torch.distributions import Categorical

from baselines.fusion import Fusion, GoalCache
from benchmark.core.config import MEMORIES
from benchmark.core.errors import UnknownNameError

#: docs/reference.md §1: 2-layer GRU, hidden 128; previous-action embedding of size 32.
HIDDEN_SIZE = 128
NUM_LAYERS = 2
ACTION_EMBED_SIZE = 32

Obs = dict[str, Tensor]


class PolicyOutput(NamedTuple):
    """One step: logits (B, n), value (B,), hidden (layers, B, 128), the goal cache."""

    logits: Tensor
    value: Tensor
    hidden: Tensor
    goal_cache: GoalCache


class Policy(nn.Module):
    """Fusion block + previous-action embedding + GRU + actor and critic heads.

    Args:
        fusion: the agent's fusion block (:mod:`baselines.fusion`).
        num_actions: ``action_space.n`` (4 for navigation).
        prev_action: feed the embedded previous action to the GRU (imitation may drop it).
        hidden_size: GRU hidden size (docs/reference.md §1: 128).
        num_layers: GRU layers (docs/reference.md §1: 2).
        memory: ``"gru"`` (the paper's recurrent policy) or ``"none"``: a feedforward
            Linear(hidden_size) + ReLU in the GRU's place, each frame on its own (the mini
            imitation protocol's documented deviation, docs/mini-protocol.md). The
            hidden state is then carried through unchanged, so every caller is the same.
    """

    def __init__(
        self,
        fusion: Fusion,
        num_actions: int,
        prev_action: bool = True,
        hidden_size: int = HIDDEN_SIZE,
        num_layers: int = NUM_LAYERS,
        memory: str = "gru",
    ):
        super().__init__()
        if memory not in MEMORIES:
            raise UnknownNameError("policy memory", memory, MEMORIES)
        self.memory = memory
        self.fusion = fusion
        self.frame_stack = int(getattr(fusion, "frames", 1))
        self.num_actions = num_actions
        self.hidden_size, self.num_layers = hidden_size, num_layers
        self.prev_action_embedding = (
            nn.Embedding(num_actions + 1, ACTION_EMBED_SIZE) if prev_action else None
        )
        rnn_in = fusion.out_features + (ACTION_EMBED_SIZE if prev_action else 0)
        self.rnn = nn.GRU(rnn_in, hidden_size, num_layers) if memory == "gru" else None
        self.feedforward = (
            nn.Sequential(nn.Linear(rnn_in, hidden_size), nn.ReLU()) if memory == "none" else None
        )
        self.actor = nn.Linear(hidden_size, num_actions)
        self.critic = nn.Linear(hidden_size, 1)
        for name, p in self.rnn.named_parameters() if self.rnn is not None else ():
            (nn.init.orthogonal_ if "weight" in name else nn.init.zeros_)(p)
        nn.init.orthogonal_(self.actor.weight, gain=0.01)
        nn.init.orthogonal_(self.critic.weight)
        nn.init.zeros_(self.actor.bias)
        nn.init.zeros_(self.critic.bias)

    @property
    def device(self) -> torch.device:
        return self.actor.weight.device

    def initial_hidden(self, batch_size: int) -> Tensor:
        """Zero GRU state (num_layers, B, hidden) on the policy's device."""
        return torch.zeros(self.num_layers, batch_size, self.hidden_size, device=self.device)

    # --- goal -------------------------------------------------------------------------
    def encode_goal(self, obs: Obs) -> GoalCache:
        """Encode ``obs["imagegoal"]`` (B, H, W, 3) uint8 into the fusion block's goal cache."""
        return self.fusion.encode_goal(obs["imagegoal"].to(self.device))

    def refresh_goal_cache(
        self, obs: Obs, masks: Tensor, goal_cache: GoalCache | None
    ) -> GoalCache:
        """Reuse ``goal_cache`` except where ``masks`` is 0 (new episode): re-encode those."""
        if goal_cache is None:
            return self.encode_goal(obs)
        start = masks.to(self.device).reshape(-1) == 0
        if not bool(start.any()):
            return goal_cache
        if bool(start.all()):
            return self.encode_goal(obs)
        idx = start.nonzero().squeeze(1)
        fresh = self.fusion.encode_goal(obs["imagegoal"].to(self.device)[idx])
        out = []
        for old, new in zip(goal_cache, fresh, strict=True):
            old = old.clone()
            old[idx] = new.to(old.dtype)
            out.append(old)
        return tuple(out)

    # --- frame stack ------------------------------------------------------------------
    def _split_cache(self, cache: GoalCache | None) -> tuple[GoalCache | None, Tensor | None]:
        if cache is None or self.frame_stack == 1:
            return cache, None
        return cache[:-1], cache[-1]

    def _stack_step(
        self, rgb: Tensor, masks: Tensor, history: Tensor | None
    ) -> tuple[Tensor, Tensor]:
        """This step's stack (B, k, [V,] H, W, 3) and the next step's history (the last
        k - 1 views); where ``masks`` is 0 (or without a history) the history is this view."""
        first = rgb[:, None].expand(-1, self.frame_stack - 1, *rgb.shape[1:])
        if history is None:
            history = first
        else:
            start = (masks == 0).reshape(-1, *([1] * (rgb.dim())))
            history = torch.where(start, first, history.to(rgb.device, rgb.dtype))
        stack = torch.cat((history, rgb[:, None]), dim=1)
        return stack, stack[:, 1:].contiguous()

    def _channels(self, stack: Tensor) -> Tensor:
        """(N, k, [V,] H, W, 3) -> (N, [V,] H, W, 3k), frames oldest first."""
        if self.frame_stack == 1:
            return stack
        moved = stack.movedim(1, -2)  # (N, [V,] H, W, k, 3)
        return moved.reshape(*moved.shape[:-2], 3 * self.frame_stack)

    # --- one step ---------------------------------------------------------------------
    def _views(self, rgb: Tensor) -> Tensor:
        # (N, H, W, 3) or (N, V, H, W, 3) -> (N, V, H, W, 3)
        return rgb.to(self.device).reshape(-1, self.fusion.num_views, *rgb.shape[-3:])

    def _rnn_input(self, features: Tensor, prev_actions: Tensor, masks: Tensor) -> Tensor:
        if self.prev_action_embedding is None:
            return features
        idx = (prev_actions.long() + 1) * (masks != 0).long()  # habitat: 0 = episode start
        return torch.cat((features, self.prev_action_embedding(idx)), dim=-1)

    def _heads(self, x: Tensor) -> tuple[Tensor, Tensor]:
        return self.actor(x), self.critic(x).squeeze(-1)

    def forward(
        self,
        obs: Obs,
        hidden: Tensor,
        prev_actions: Tensor,
        masks: Tensor,
        goal_cache: GoalCache | None = None,
    ) -> PolicyOutput:
        """One step for a batch of B environments.

        Args:
            obs: ``rgb`` uint8 (B, H, W, 3) or (B, V, H, W, 3); ``imagegoal`` (B, H, W, 3).
            hidden: GRU state (num_layers, B, hidden).
            prev_actions: (B,) long, the previous step's actions (any value at a start).
            masks: (B,) float or bool, 0 at an episode start.
            goal_cache: the previous step's cache, or None to encode every goal.
        """
        dev = self.device
        masks = masks.to(dev).reshape(-1).float()
        goal, history = self._split_cache(goal_cache)
        goal = self.refresh_goal_cache(obs, masks, goal)
        rgb = obs["rgb"].to(dev)
        if self.frame_stack > 1:
            stack, history = self._stack_step(rgb, masks, history)
            rgb = self._channels(stack)
        features = self.fusion(self._views(rgb), goal)
        goal_cache = goal if history is None else (*goal, history)
        x = self._rnn_input(features, prev_actions.to(dev).reshape(-1), masks)
        if self.rnn is None:
            logits, value = self._heads(self.feedforward(x))
            return PolicyOutput(logits, value, hidden.to(dev), goal_cache)
        out, hidden = self.rnn(x[None], hidden.to(dev) * masks[None, :, None])
        logits, value = self._heads(out[0])
        return PolicyOutput(logits, value, hidden, goal_cache)

    @torch.no_grad()
    def act(
        self,
        obs: Obs,
        hidden: Tensor,
        prev_actions: Tensor,
        masks: Tensor,
        deterministic: bool = False,
        goal_cache: GoalCache | None = None,
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, GoalCache]:
        """Sample (or argmax) actions: (actions, log_probs, value, hidden, goal_cache)."""
        out = self(obs, hidden, prev_actions, masks, goal_cache)
        dist = Categorical(logits=out.logits)
        actions = out.logits.argmax(-1) if deterministic else dist.sample()
        return actions, dist.log_prob(actions), out.value, out.hidden, out.goal_cache

    # --- sequences (training) ---------------------------------------------------------
    def sequence_forward(
        self,
        obs: Obs,
        hidden: Tensor,
        prev_actions: Tensor,
        masks: Tensor,
        goal_cache: GoalCache | None = None,
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Logits (T, B, n), values (T, B) and the final hidden over a (T, B) rollout.

        ``obs`` tensors have leading (T, B) axes (with a frame stack ``rgb`` is
        (T, B, k, [V,] H, W, 3), stacked by the caller); ``goal_cache``, if given, is flat
        (T*B, ...); otherwise each episode's goal is encoded once (:meth:`sequence_goal_cache`).
        The GRU runs over the spans between episode starts, as habitat's masked GRU.
        """
        t, b = masks.shape[:2]
        dev = self.device
        flat = {k: v.to(dev).flatten(0, 1) for k, v in obs.items()}
        masks = masks.to(dev).float()
        if goal_cache is None:
            goal_cache = self.sequence_goal_cache(flat["imagegoal"], masks)
        # SF trained with a random shift: its unshifted pair's matches (imitation.augment)
        extra = {"matches": flat["matches"]} if "matches" in flat else {}
        rgb = flat["rgb"]
        if self.frame_stack > 1:
            if rgb.dim() < 5 or rgb.shape[1] != self.frame_stack:
                raise ValueError(
                    f"a policy with a stack of {self.frame_stack} frames trains on rgb shaped "
                    f"(T, B, {self.frame_stack}, [V,] H, W, 3), got {tuple(obs['rgb'].shape)}"
                )
            rgb = self._channels(rgb)
        features = self.fusion(self._views(rgb), goal_cache, **extra).reshape(t, b, -1)
        x = self._rnn_input(features, prev_actions.to(dev), masks)
        if self.rnn is None:
            logits, value = self._heads(self.feedforward(x))
            return logits, value, hidden.to(dev)
        starts = ((masks[1:] == 0).any(dim=1).nonzero().squeeze(-1) + 1).tolist()
        bounds = [0, *starts, t]
        hidden = hidden.to(dev)
        outs = []
        for s, e in pairwise(bounds):
            out, hidden = self.rnn(x[s:e], hidden * masks[s][None, :, None])
            outs.append(out)
        logits, value = self._heads(torch.cat(outs, dim=0))
        return logits, value, hidden

    def sequence_goal_cache(self, goals: Tensor, masks: Tensor) -> GoalCache:
        """The flat (T*B, ...) goal cache of a (T, B) rollout, encoding each goal once.

        The goal is constant between episode starts, so only the frames at t = 0 or with
        mask 0 are encoded and every other frame reuses its episode's encoding (gradients
        flow into the shared encoding). ``goals`` is flat (T*B, H, W, 3). In train mode
        the goal normaliser's running statistics therefore see each episode's goal once,
        not once per frame (the same as in rollouts, which cache the goal).
        """
        t, b = masks.shape[:2]
        new = masks == 0
        new[0] = True
        steps = torch.arange(t, device=masks.device)[:, None].expand(t, b)
        last = torch.where(new, steps, torch.zeros_like(steps)).cummax(dim=0).values
        source = (last * b + torch.arange(b, device=masks.device)[None]).reshape(-1)
        fresh = new.reshape(-1).nonzero().squeeze(1)
        if len(fresh) == t * b:
            return self.fusion.encode_goal(goals)
        slot = torch.empty(t * b, dtype=torch.long, device=masks.device)
        slot[fresh] = torch.arange(len(fresh), device=masks.device)
        encoded = self.fusion.encode_goal(goals[fresh])
        return tuple(g[slot[source]] for g in encoded)

    def evaluate_actions(
        self,
        obs: Obs,
        hidden: Tensor,
        prev_actions: Tensor,
        masks: Tensor,
        actions: Tensor,
        goal_cache: GoalCache | None = None,
    ) -> tuple[Tensor, Tensor, Tensor]:
        """(log_probs, entropy, value), each (T, B), of ``actions`` (T, B) for PPO."""
        logits, value, _ = self.sequence_forward(obs, hidden, prev_actions, masks, goal_cache)
        dist = Categorical(logits=logits)
        return dist.log_prob(actions.to(self.device).long()), dist.entropy(), value
