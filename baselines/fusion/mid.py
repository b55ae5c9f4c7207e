"""Mid fusion (FGPrompt-MF): FiLM of the observation ResNet's stages by goal activations.

As the released ``src/midfusion.py`` (docs/reference.md §1): the observation and the goal each go
through their own ResNet; after stage i of the observation network its output x becomes
``gamma_i * x + beta_i``, where gamma_i and beta_i are mapped from the goal network's stage-i
activations. Only the observation features go on to the compression head and the GRU.

Mappings (paper Tables "How to map activation into affine factors?" and supp. Tables 4-5):

- ``fghr`` (default): fine-grained / high-resolution mapping, two 1x1 convs C -> C keep the
  goal activation's resolution, so gamma and beta are per pixel.
- ``semantic``: the goal activation of each stage is average-pooled first (Linear C -> C),
  so gamma and beta are per channel (the released ``film_reduction="global"``).
- ``semantic-last``: gamma and beta of every fused stage come from one semantic goal
  embedding of the last layer (the goal trunk's 512-d compressed output -> FC 128, as
  the late-fusion baseline's goal embedding), via Linear 128 -> C.
- ``attention``: supp. D's self-attention in place of FiLM: queries from the goal's
  flattened stage activation, keys and values from the observation's; the attended
  sequence is added to the observation activation (a residual, so that the observation
  path survives, which FiLM's affine map also allows).

``layers`` picks the fused stages (0-based): (0, 1, 2, 3) is "depth 4", (0,) "depth 1"
and "layer 1", (3,) "layer 4". Only the mappings of fused stages and the goal stages they
read are built, so a variant's parameter count is what it trains (the released code
builds all four FiLM pairs and the whole goal ResNet regardless, leaving the unused ones
without gradient).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from baselines.encoders import (
    ImageNormalizer,
    ResNet,
    compression,
    fc_relu,
    final_spatial,
)
from baselines.fusion import EMBED_SIZE, Fusion, GoalCache, check_views, per_view

MAPPINGS = ("fghr", "semantic", "semantic-last", "attention")


class _Attention(nn.Module):
    """Single-head cross-sequence attention: goal queries, observation keys and values."""

    def __init__(self, channels: int):
        super().__init__()
        self.q = nn.Linear(channels, channels)
        self.kv = nn.Linear(channels, 2 * channels)
        self.out = nn.Linear(channels, channels)

    def query(self, goal_act: Tensor) -> Tensor:
        return self.q(goal_act.flatten(2).transpose(1, 2))  # (N, HW, C)

    def forward(self, x: Tensor, query: Tensor) -> Tensor:
        n, c, h, w = x.shape
        k, v = self.kv(x.flatten(2).transpose(1, 2)).chunk(2, dim=-1)
        y = nn.functional.scaled_dot_product_attention(query, k, v)
        return x + self.out(y).transpose(1, 2).reshape(n, c, h, w)


class MidFusion(Fusion):
    """FiLM-conditioned observation ResNet.

    Args:
        image_hw: image height and width (128x128 paper, 64x64 CPU profile).
        num_views: observation views V; every view is modulated by the same goal.
        backbone: ``resnet9`` (paper), ``resnet18`` or ``resnet50``.
        layers: 0-based indices of the fused stages (released default [0, 1, 2, 3]).
        mapping: ``fghr``, ``semantic``, ``semantic-last`` or ``attention``.
    """

    def __init__(
        self,
        image_hw: tuple[int, int] = (128, 128),
        num_views: int = 1,
        backbone: str = "resnet9",
        layers: Sequence[int] = (0, 1, 2, 3),
        mapping: str = "fghr",
    ):
        super().__init__()
        if mapping not in MAPPINGS:
            raise ValueError(f"mid-fusion mapping must be one of {MAPPINGS}, got '{mapping}'")
        self.layers = tuple(sorted(set(layers)))
        if not self.layers or not all(0 <= i < 4 for i in self.layers):
            raise ValueError(f"fused layers must be a non-empty subset of 0..3, got {layers}")
        self.mapping, self.num_views = mapping, num_views
        self.obs_norm, self.goal_norm = ImageNormalizer(3), ImageNormalizer(3)
        self.obs_net = ResNet(3, backbone)
        self.goal_net = ResNet(3, backbone)
        # Goal stages past the deepest one used would get no gradient: drop them.
        del self.goal_net.layers[4 if mapping == "semantic-last" else self.layers[-1] + 1 :]
        spatial = final_spatial(image_hw)
        self.compression = compression(self.obs_net.final_channels, spatial)
        flat = round(512 / math.prod(spatial)) * math.prod(spatial)
        self.visual_fc = fc_relu(num_views * flat, EMBED_SIZE)
        chans = self.obs_net.stage_channels
        if mapping == "semantic-last":
            self.goal_compression = compression(self.goal_net.final_channels, spatial)
            self.goal_fc = fc_relu(flat, EMBED_SIZE)
        maps: dict[str, nn.Module] = {}
        for i in self.layers:
            c = chans[i]
            if mapping == "fghr":
                maps[str(i)] = nn.Conv2d(c, 2 * c, 1)  # gamma and beta: two 1x1 convs C->C
            elif mapping == "semantic":
                maps[str(i)] = nn.Linear(c, 2 * c)
            elif mapping == "semantic-last":
                maps[str(i)] = nn.Linear(EMBED_SIZE, 2 * c)
            else:
                maps[str(i)] = _Attention(c)
        self.maps = nn.ModuleDict(maps)
        self.out_features = EMBED_SIZE

    def goal_activations(self, goal: Tensor) -> list[Tensor]:
        """Stage outputs of the goal network, up to the deepest fused stage."""
        x = self.goal_net.stem(self.goal_norm(goal))
        acts = []
        for layer in self.goal_net.layers:
            x = layer(x)
            acts.append(x)
        return acts

    def encode_goal(self, goal: Tensor) -> GoalCache:
        """Per fused stage: (gamma, beta) for FiLM, or the attention queries."""
        acts = self.goal_activations(goal)
        cache: list[Tensor] = []
        if self.mapping == "semantic-last":
            emb = self.goal_fc(self.goal_compression(acts[-1]))
        for i in self.layers:
            m = self.maps[str(i)]
            if self.mapping == "attention":
                cache.append(m.query(acts[i]))
                continue
            if self.mapping == "fghr":
                gb = m(acts[i])  # (N, 2C, h, w)
            elif self.mapping == "semantic":
                gb = m(acts[i].mean(dim=(2, 3)))[:, :, None, None]
            else:
                gb = m(emb)[:, :, None, None]
            cache.extend(gb.chunk(2, dim=1))
        return tuple(cache)

    def observation_features(self, obs: Tensor, cache: GoalCache | None) -> Tensor:
        """Normalised (N, 3, H, W) -> (N, 512); ``cache=None`` runs the plain encoder."""
        x = self.obs_net.stem(obs)
        it = iter(cache) if cache is not None else None
        for i, layer in enumerate(self.obs_net.layers):
            x = layer(x)
            if it is None or i not in self.layers:
                continue
            if self.mapping == "attention":
                x = self.maps[str(i)](x, next(it))
            else:
                gamma, beta = next(it), next(it)
                x = gamma * x + beta
        return self.compression(x)

    def forward(self, views: Tensor, goal_cache: GoalCache) -> Tensor:
        check_views(views, self.num_views)
        b = views.shape[0]
        obs = self.obs_norm(views.flatten(0, 1))
        x = self.observation_features(obs, per_view(goal_cache, self.num_views))
        return self.visual_fc(x.reshape(b, -1))


def identity_film_cache(fusion: MidFusion, goal: Tensor) -> GoalCache:
    """A cache with gamma = 1 and beta = 0 at every fused stage (for tests and probes)."""
    if fusion.mapping == "attention":
        raise ValueError("attention has no FiLM factors")
    out: list[Tensor] = []
    for t in fusion.encode_goal(goal):
        out.append(torch.ones_like(t) if len(out) % 2 == 0 else torch.zeros_like(t))
    return tuple(out)
