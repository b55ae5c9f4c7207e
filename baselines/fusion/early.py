"""Early fusion (FGPrompt-EF): goal and observation combined at the pixel level, one trunk.

Three ways to combine the two images (paper Table "How to perform early fusion?"):

- ``channel`` (default, 78.9% SR): stack on the channel axis, a 6-channel input; the stem
  becomes a 1x1 conv 96 -> 32 after SpaceToDepth (docs/reference.md §1).
- ``edge`` (54.8%): put them side by side, an H x 2W image.
- ``stack3d`` (20.5%): stack them on a new depth axis of size 2 and use 3D convolutions.

The goal cache holds the normalised goal image, so early fusion saves only the goal's
preprocessing per step: the whole point of EF is that the goal passes through the trunk
together with each observation.

A frame stack (``frames`` = k > 1, the mini protocol's cheap memory, issue 36): the last k
observations arrive as 3k channels (oldest first, :class:`baselines.policy.Policy` keeps
them) and enter the trunk together with the goal as 3k + 3 channels (``channel`` mode).
"""

from __future__ import annotations

import torch
from torch import Tensor

from baselines.encoders import ImageNormalizer, ResNetTrunk, fc_relu
from baselines.fusion import EMBED_SIZE, Fusion, GoalCache, check_views, per_view

MODES = ("channel", "edge", "stack3d")


class EarlyFusion(Fusion):
    """One trunk over the pixel-level combination of observation and goal.

    Args:
        image_hw: image height and width (128x128 paper, 64x64 CPU profile).
        num_views: observation views V; each view is combined with the same goal.
        backbone: ``resnet9`` (paper), ``resnet18`` or ``resnet50`` (2D modes only).
        mode: ``channel``, ``edge`` or ``stack3d``.
        frames: observation frames per view stacked on the channel axis (``channel`` only).
    """

    def __init__(
        self,
        image_hw: tuple[int, int] = (128, 128),
        num_views: int = 1,
        backbone: str = "resnet9",
        mode: str = "channel",
        frames: int = 1,
    ):
        super().__init__()
        if mode not in MODES:
            raise ValueError(f"early-fusion mode must be one of {MODES}, got '{mode}'")
        if frames < 1 or (frames > 1 and mode != "channel"):
            raise ValueError(f"a stack of {frames} frames needs early fusion's channel mode")
        self.mode, self.num_views, self.frames = mode, num_views, frames
        # Per-channel statistics: two 3-channel normalisers equal the released code's one
        # 6-channel RunningMeanAndVar, and let the goal's be computed once per episode.
        self.obs_norm = ImageNormalizer(3)
        self.goal_norm = ImageNormalizer(3)
        h, w = image_hw
        if mode == "channel":
            self.trunk = ResNetTrunk(3 * frames + 3, backbone, image_hw)
        elif mode == "edge":
            self.trunk = ResNetTrunk(3, backbone, (h, 2 * w))
        else:
            self.trunk = ResNetTrunk(3, backbone, image_hw, dims=3, depth=2)
        self.visual_fc = fc_relu(num_views * self.trunk.out_features, EMBED_SIZE)
        self.out_features = EMBED_SIZE

    def encode_goal(self, goal: Tensor) -> GoalCache:
        return (self.goal_norm(goal),)

    def combine(self, obs: Tensor, goal: Tensor) -> Tensor:
        """Normalised (N, 3, H, W) observation and goal -> the trunk's input."""
        if self.mode == "channel":
            return torch.cat((obs, goal), dim=1)  # observation first, as the released code
        if self.mode == "edge":
            return torch.cat((obs, goal), dim=3)
        return torch.stack((obs, goal), dim=2)  # (N, 3, 2, H, W)

    def forward(self, views: Tensor, goal_cache: GoalCache) -> Tensor:
        check_views(views, self.num_views)
        b = views.shape[0]
        if self.frames > 1:  # (N, H, W, 3k) -> each frame normalised as one image
            n, h, w, _ = views.flatten(0, 1).shape
            frames = views.reshape(n, h, w, self.frames, 3).permute(0, 3, 1, 2, 4)
            obs = self.obs_norm(frames.flatten(0, 1)).reshape(n, 3 * self.frames, h, w)
        else:
            obs = self.obs_norm(views.flatten(0, 1))
        (goal,) = per_view(goal_cache, self.num_views)
        x = self.trunk(self.combine(obs, goal))
        return self.visual_fc(x.reshape(b, -1))
