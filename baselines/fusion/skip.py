"""Skip fusion (FGPrompt-SF): late fusion plus the positions of keypoint matches.

The paper (Eq. for ``z_fusion = z_g + z_o + FC(z_k)``; docs/reference.md §1): the top-k = 128
matches between goal and observation, as normalised (x0, y0, x1, y1), padded with -1, go
through FC 512 -> 64 + ReLU and join the two late-fusion embeddings. Representations
(supp. C, Table 2): ``position`` (default, 52.5% SR), ``descriptors`` (each match's mean
descriptor, 38.1%) and ``both`` (43.2%).

The paper matched with SuperPoint + SuperGlue; this suite uses SIFT (OpenCV or batched
kornia) because those pretrained weights cannot be downloaded here (see
:mod:`baselines.matchers`). The matcher is fixed, not learned: no gradient flows through it,
and its output depends on the pixels alone. So results are memoised by content: a goal's
keypoints once per goal image (an episode's goal is extracted once, not at every frame of
a BC batch) and, in training mode, each (view, goal) pair's match vector (BC/DAgger epochs
and PPO's update epochs revisit the same frames; SIFT dominates SF's cost). The goal cache
carries the goal's pixels; its keypoints are extracted when first matched.

Random-shift augmentation moves the pixels every epoch, which would defeat the memo: the
imitation trainer therefore hands SF the match vector of the *unshifted* pair
(``forward(..., matches=)``, :func:`baselines.trainers.imitation.augment`) while both
encoders see the shifted images, and evaluation matches the unshifted images it is given.
The match branch is thus not augmented (docs/mini-protocol.md).
"""

from __future__ import annotations

import hashlib
import warnings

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
#: Memory for memoised goal keypoints (every mode) before that memo is cleared.
GOAL_MEMO_BYTES = 256 << 20


class _Memo:
    """Tensors by content digest, up to ``limit`` bytes; once full, new results are not kept
    (so a working set larger than the limit still hits on the part that fits) and a warning
    says so once."""

    def __init__(self, limit: int, what: str):
        self.limit, self.what, self.items, self.bytes, self.warned = limit, what, {}, 0, False

    def put(self, key: bytes, value: tuple[Tensor, ...]) -> None:
        size = sum(t.numel() * t.element_size() for t in value)
        if self.bytes + size > self.limit:
            if not self.warned:
                warnings.warn(
                    f"skip fusion: the memo of {self.what} is full ({self.limit >> 20} "
                    "MiB); later ones are recomputed",
                    stacklevel=3,
                )
                self.warned = True
            return
        self.items[key] = value
        self.bytes += size


def _digests(*images: Tensor) -> list[bytes]:
    """One 16-byte digest per sample of the concatenated uint8 pixels of ``images``."""
    arrays = [x.detach().cpu().reshape(x.shape[0], -1).numpy() for x in images]
    keys = []
    for i in range(arrays[0].shape[0]):
        h = hashlib.blake2b(arrays[0][i].tobytes(), digest_size=16)
        for a in arrays[1:]:
            h.update(a[i].tobytes())
        keys.append(h.digest())
    return keys


def _pad(rows: list[Tensor], n: int, fill: float | bool) -> Tensor:
    out = rows[0].new_full((len(rows), n, *rows[0].shape[1:]), fill)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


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
        self._memo = _Memo(MEMO_BYTES, "match vectors")
        self._goal_memo = _Memo(GOAL_MEMO_BYTES, "goal keypoints")

    def encode_goal(self, goal: Tensor) -> GoalCache:
        (embedding,) = super().encode_goal(goal)
        return (embedding, goal)

    def goal_features(self, goals: Tensor) -> Features:
        """Keypoints of uint8 goals (B, H, W, 3), each distinct goal image extracted once."""
        if not len(goals):
            return self.matcher.extract(goals)
        keys = _digests(goals)
        fresh_rows = self._fresh(
            keys,
            self._goal_memo,
            lambda idx: self._extract_goals(goals[torch.tensor(idx, device=goals.device)]),
        )
        rows = [self._goal_memo.items.get(k) or fresh_rows[k] for k in keys]
        n = max(2, max((len(r[0]) for r in rows), default=0))
        fills = (0.0, 0.0, False)
        xy, desc, valid = (_pad([r[c] for r in rows], n, f) for c, f in enumerate(fills))
        return Features(xy.to(goals.device), desc.to(goals.device), valid.to(goals.device))

    def _extract_goals(self, goals: Tensor) -> list[tuple[Tensor, ...]]:
        f = self.matcher.extract(goals)
        # clone: a CPU slice would keep the whole padded batch alive in the memo
        return [tuple(t[j][f.valid[j]].cpu().clone() for t in f) for j in range(len(goals))]

    @staticmethod
    def _fresh(keys: list[bytes], memo: _Memo, compute) -> dict:
        """``compute(indices)`` for the samples whose key is not in ``memo``, each distinct key
        once (a BC batch repeats a goal at every frame of its chunk); store and return them.
        A batch of memo hits computes and copies nothing."""
        first: dict[bytes, int] = {}
        for i, k in enumerate(keys):
            if k not in memo.items:
                first.setdefault(k, i)
        if not first:
            return {}
        rows = dict(zip(first, compute(list(first.values())), strict=True))
        for k, row in rows.items():
            memo.put(k, row)
        return rows

    def match_vector(self, views: Tensor, goals: Tensor, memo: bool | None = None) -> Tensor:
        """(B, V * 128 * per-match size): matches of every view (B, V, H, W, 3) with its
        sample's goal (B, H, W, 3), both uint8; memoised by content when ``memo`` (default:
        in training mode)."""
        if not (self.training if memo is None else memo):
            return self._match_vector(views, goals)
        keys = _digests(views, goals)

        def compute(idx: list[int]) -> list[tuple[Tensor]]:
            i = torch.tensor(idx, device=views.device)
            return [(row,) for row in self._match_vector(views[i], goals[i]).cpu()]

        fresh = self._fresh(keys, self._memo, compute)
        rows = [(self._memo.items.get(k) or fresh[k])[0] for k in keys]
        return torch.stack(rows).to(views.device)

    def _match_vector(self, views: Tensor, goals: Tensor) -> Tensor:
        b = views.shape[0]
        obs = self.matcher.extract(views.flatten(0, 1))
        goal = Features(*per_view(tuple(self.goal_features(goals)), self.num_views))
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

    def forward(
        self, views: Tensor, goal_cache: GoalCache, matches: Tensor | None = None
    ) -> Tensor:
        """``matches``: a precomputed :meth:`match_vector` (the trainer's unshifted pair)."""
        check_views(views, self.num_views)
        embedding, goals = goal_cache
        z = torch.cat((self.observation_embedding(views), embedding), dim=1)
        if matches is None:
            matches = self.match_vector(views, goals)
        return torch.cat((z, self.match_fc(matches.to(z.dtype))), dim=1)
