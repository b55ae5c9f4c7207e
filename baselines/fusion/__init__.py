"""Fusion blocks: the one part in which the learned agents differ.

One interface, one module per family (docs/architecture.md "Style", rule 3).

A fusion block turns the observation views and the goal image into the feature vector that
the policy's GRU reads. Every block has the same interface:

- ``encode_goal(goal)`` takes the goal images, uint8 (B, H, W, 3), and returns the goal
  cache: a tuple of batch-first tensors. The goal is fixed within an episode, so the policy
  computes it once per episode and reuses it at every step.
- ``forward(views, goal_cache)`` takes the observation views, uint8 (B, V, H, W, 3) (V = 1,
  or 4 for the panoramic front/left/right/back cameras), and returns (B, out_features).
  Each view is fused with the same goal and the per-view outputs are concatenated before
  the visual FC, as the paper's 4-RGB setting does (supp. B).

Families (paper Table "Comparison of different goal prompting methods"):
:mod:`~baselines.fusion.late` (baseline and tied), :mod:`~baselines.fusion.early` (EF),
:mod:`~baselines.fusion.mid` (MF) and :mod:`~baselines.fusion.skip` (SF).
"""

from __future__ import annotations

from torch import Tensor, nn

#: docs/reference.md §1: visual FC 512 -> 128 and goal FC -> 128 (``goal_embedding_size``).
EMBED_SIZE = 128

GoalCache = tuple[Tensor, ...]


class Fusion(nn.Module):
    """Base class of the fusion blocks.

    Attributes:
        out_features: size of the vector returned by :meth:`forward`.
        num_views: number of observation views V the block was built for.
    """

    out_features: int
    num_views: int
    frames: int = 1
    """Observation frames per view, stacked on the channel axis (3 * frames channels)."""

    def encode_goal(self, goal: Tensor) -> GoalCache:  # pragma: no cover - abstract
        """Goal images uint8 (B, H, W, 3) -> goal cache (tuple of (B, ...) tensors)."""
        raise NotImplementedError

    def forward(self, views: Tensor, goal_cache: GoalCache) -> Tensor:  # pragma: no cover
        """Views uint8 (B, V, H, W, 3) and the goal cache -> features (B, out_features)."""
        raise NotImplementedError


def per_view(cache: GoalCache, num_views: int) -> GoalCache:
    """Repeat each cached goal tensor for the V views of its sample ((B,...) -> (B*V,...))."""
    if num_views == 1:
        return cache
    return tuple(t.repeat_interleave(num_views, dim=0) for t in cache)


def check_views(views: Tensor, num_views: int) -> None:
    """Raise a clear error when the view axis does not match the block's build."""
    if views.dim() != 5 or views.shape[1] != num_views or views.shape[-1] % 3:
        raise ValueError(
            f"expected views shaped (B, {num_views}, H, W, 3), got {tuple(views.shape)}"
        )
