"""Late fusion: the paper's baseline (separate encoders) and the tied-encoder variant.

Baseline ("Separate modeling", paper Tables "Comparison of different goal prompting
methods" and "Does joint modeling work?"): the observation and the goal each go through
their own ResNet trunk and FC; the two 128-d embeddings are concatenated. Tied ("Tied
modeling", following Mem-Aug): one trunk, normaliser included, encodes both images, as the
released code's ``tie_inputs_and_goal_param`` does; the two FCs stay separate.
"""

from __future__ import annotations

import torch
from torch import Tensor

from baselines.encoders import ImageNormalizer, ResNetTrunk, fc_relu
from baselines.fusion import EMBED_SIZE, Fusion, GoalCache, check_views


class LateFusion(Fusion):
    """Concatenate separately computed observation and goal embeddings.

    Args:
        image_hw: image height and width (128x128 paper, 64x64 CPU profile).
        num_views: observation views V (1, or 4 for the panorama).
        backbone: ``resnet9`` (paper), ``resnet18`` or ``resnet50``.
        tied: share the observation trunk (and its normaliser) with the goal.
    """

    def __init__(
        self,
        image_hw: tuple[int, int] = (128, 128),
        num_views: int = 1,
        backbone: str = "resnet9",
        tied: bool = False,
    ):
        super().__init__()
        self.num_views = num_views
        self.obs_norm = ImageNormalizer(3)
        self.obs_trunk = ResNetTrunk(3, backbone, image_hw)
        if tied:
            self.goal_norm, self.goal_trunk = self.obs_norm, self.obs_trunk
        else:
            self.goal_norm = ImageNormalizer(3)
            self.goal_trunk = ResNetTrunk(3, backbone, image_hw)
        # docs/reference.md §1 / released NavNet: visual_fc over the V concatenated views.
        self.visual_fc = fc_relu(num_views * self.obs_trunk.out_features, EMBED_SIZE)
        self.goal_fc = fc_relu(self.goal_trunk.out_features, EMBED_SIZE)
        self.out_features = 2 * EMBED_SIZE

    def encode_goal(self, goal: Tensor) -> GoalCache:
        return (self.goal_fc(self.goal_trunk(self.goal_norm(goal))),)

    def observation_embedding(self, views: Tensor) -> Tensor:
        """Views (B, V, H, W, 3) -> (B, 128): each view through the trunk, then one FC."""
        check_views(views, self.num_views)
        b = views.shape[0]
        x = self.obs_trunk(self.obs_norm(views.flatten(0, 1)))
        return self.visual_fc(x.reshape(b, -1))

    def forward(self, views: Tensor, goal_cache: GoalCache) -> Tensor:
        return torch.cat((self.observation_embedding(views), goal_cache[0]), dim=1)
