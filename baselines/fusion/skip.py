"""Skip fusion (FGPrompt-SF): late fusion plus the positions of keypoint matches.

The paper (Eq. for ``z_fusion = z_g + z_o + FC(z_k)``; docs/reference.md §1): the top-k = 128
matches between goal and observation, as normalised (x0, y0, x1, y1), padded with -1, go
through FC 512 -> 64 + ReLU and join the two late-fusion embeddings. Representations
(supp. C, Table 2): ``position`` (default, 52.5% SR), ``descriptors`` (each match's mean
descriptor, 38.1%) and ``both`` (43.2%).

The paper matched with SuperPoint + SuperGlue; this suite uses SIFT (OpenCV or batched
kornia) because those pretrained weights cannot be downloaded here (see
:mod:`baselines.matchers`). The matcher is fixed, not learned: no gradient flows through it.
The goal's keypoints are part of the goal cache, so each step extracts only the views'.
"""

from __future__ import annotations

import hashlib

import torch
from torch import Tensor

from baselines.encoders import fc_relu
from baselines.fusion import GoalCache, check_views, per_view
from baselines.fusion.late import LateFusion
from baselines.matchers import DESCRIPTOR_SIZE, TOP_K, Features, build_matcher

REPRESENTATIONS = ("position", "descriptors", "both")
#: docs/reference.md §1: FC 512 -> 64 + ReLU on the match vector.
MATCH_EMBED_SIZE = 64
#: Memory for memoised match vectors (training mode) before the memo is cleared.
MEMO_BYTES = 1 << 30


class SkipFusion(LateFusion):
    """Late fusion with a keypoint-match branch.

    Args:
        image_hw: image height and width (128x128 paper, 64x64 CPU profile).
        num_views: observation views V; each view is matched with the goal.
        backbone: ``resnet9`` (paper), ``resnet18`` or ``resnet50``.
        matcher: ``opencv`` (CPU SIFT) or ``torch`` (batched kornia SIFT, CPU or GPU).
        representation: ``position``, ``descriptors`` or ``both``.
    """

    def __init__(
        self,
        image_hw: tuple[int, int] = (128, 128),
        num_views: int = 1,
        backbone: str = "resnet9",
        matcher: str = "opencv",
        representation: str = "position",
    ):
        super().__init__(image_hw, num_views, backbone, tied=False)
        if representation not in REPRESENTATIONS:
            raise ValueError(
                f"skip-fusion representation must be one of {REPRESENTATIONS}, "
                f"got '{representation}'"
            )
        self.image_hw, self.representation = tuple(image_hw), representation
        self.matcher = build_matcher(matcher)  # a plain object: no parameters, no state_dict
        per_match = {"position": 4, "descriptors": DESCRIPTOR_SIZE}
        per_match["both"] = 4 + DESCRIPTOR_SIZE
        self.match_fc = fc_relu(num_views * TOP_K * per_match[representation], MATCH_EMBED_SIZE)
        self.out_features += MATCH_EMBED_SIZE
        self._memo: dict[bytes, Tensor] = {}
        self._memo_bytes = 0

    def encode_goal(self, goal: Tensor) -> GoalCache:
        (embedding,) = super().encode_goal(goal)
        return (embedding, *self.matcher.extract(goal))

    def match_vector(self, views: Tensor, goal_features: Features) -> Tensor:
        """(B, V * 128 * per-match size): matches of every view with its goal.

        In training mode results are memoised by content (the view's pixels and its goal's
        keypoints): the matcher has no parameters, and BC/DAgger epochs and PPO's update
        epochs revisit the same frames, whose SIFT extraction dominates SF's cost.
        """
        if not self.training:
            return self._match_vector(views, goal_features)
        keys = self._memo_keys(views, goal_features)
        missing = [i for i, k in enumerate(keys) if k not in self._memo]
        if missing:
            idx = torch.tensor(missing, device=views.device)
            sub = Features(*(t[idx] for t in goal_features))  # goal features are (B, ...)
            fresh = self._match_vector(views[idx], sub).cpu()
            if self._memo_bytes + fresh.numel() * fresh.element_size() > MEMO_BYTES:
                self._memo.clear()
                self._memo_bytes = 0
            for i, row in zip(missing, fresh, strict=True):
                self._memo[keys[i]] = row
            self._memo_bytes += fresh.numel() * fresh.element_size()
        return torch.stack([self._memo[k] for k in keys]).to(views.device)

    @staticmethod
    def _memo_keys(views: Tensor, goal_features: Features) -> list[bytes]:
        # The goal's valid keypoints only: the output does not depend on the padding.
        xy, desc, valid = (t.detach().cpu() for t in goal_features)
        pixels = views.detach().cpu().reshape(views.shape[0], -1).numpy()
        keys = []
        for i in range(views.shape[0]):
            h = hashlib.blake2b(pixels[i].tobytes(), digest_size=16)
            h.update(xy[i][valid[i]].numpy().tobytes())
            h.update(desc[i][valid[i]].numpy().tobytes())
            keys.append(h.digest())
        return keys

    def _match_vector(self, views: Tensor, goal_features: Features) -> Tensor:
        b = views.shape[0]
        obs = self.matcher.extract(views.flatten(0, 1))
        goal = Features(*per_view(tuple(goal_features), self.num_views))
        out = self.matcher.match_features(
            obs, goal, self.image_hw, return_descriptors=self.representation != "position"
        )
        if self.representation == "position":
            parts = [out]
        elif self.representation == "descriptors":
            parts = [out[1]]
        else:
            parts = [out[0], out[1]]
        return torch.cat([p.flatten(1) for p in parts], dim=1).reshape(b, -1)

    def forward(self, views: Tensor, goal_cache: GoalCache) -> Tensor:
        check_views(views, self.num_views)
        embedding, *goal_features = goal_cache
        z = torch.cat((self.observation_embedding(views), embedding), dim=1)
        matches = self.match_vector(views, Features(*goal_features)).to(z.dtype)
        return torch.cat((z, self.match_fc(matches)), dim=1)
