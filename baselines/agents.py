"""Build the learned agents (baseline, tied, ef, mf, sf) and their ablation variants.

Each variant is a fixed set of fusion-block arguments taken from the paper's tables
(``baselines/variants.py``, which also holds the one-line descriptions the registry
shows); ``benchmark list`` shows :func:`parameter_count` next to them.

Example:
    >>> import gymnasium
    >>> policy = build("mf", "depth2", nav_observation_space(64), gymnasium.spaces.Discrete(4))
    >>> policy.fusion.layers
    (0, 1)
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any

import gymnasium
import numpy as np
import torch

from baselines.fusion import Fusion
from baselines.fusion.early import EarlyFusion
from baselines.fusion.late import LateFusion
from baselines.fusion.mid import MidFusion
from baselines.fusion.skip import SkipFusion
from baselines.policy import Obs, Policy
from baselines.variants import VARIANTS as _TABLE
from benchmark.core.errors import UnknownNameError
from benchmark.core.seeding import rng

#: family -> variant -> fusion arguments (the table, with descriptions and the paper's
#: tables each comes from, is ``baselines/variants.py``).
VARIANTS: MappingProxyType[str, MappingProxyType[str, dict[str, Any]]] = MappingProxyType(
    {f: MappingProxyType({v: row.kwargs for v, row in rows.items()}) for f, rows in _TABLE.items()}
)

_FUSION: dict[str, type[Fusion]] = {
    "baseline": LateFusion,
    "tied": LateFusion,
    "ef": EarlyFusion,
    "mf": MidFusion,
    "sf": SkipFusion,
}
#: Families whose fusion block takes a frame stack (``frames`` > 1; baselines/policy.py).
FRAME_STACKS = ("ef",)

# Overrides each family accepts besides prev_action, memory, frames and device.
_FUSION_OVERRIDES = {
    "baseline": ("backbone",),
    "tied": ("backbone",),
    "ef": ("backbone",),
    "mf": ("backbone", "layers"),
    "sf": ("backbone", "matcher", "representation"),
}

#: Paper sec. 4.1: 128x128 RGB; four actions (STOP, FORWARD, LEFT, RIGHT).
NAV_IMAGE_SIZE = 128
NAV_NUM_ACTIONS = 4


def nav_observation_space(size: int = NAV_IMAGE_SIZE, views: int = 1) -> gymnasium.spaces.Dict:
    """The navigation observation space: ``rgb`` (H, W, 3) or (V, H, W, 3), ``imagegoal``."""
    rgb_shape = (size, size, 3) if views == 1 else (views, size, size, 3)
    return gymnasium.spaces.Dict(
        {
            "rgb": gymnasium.spaces.Box(0, 255, rgb_shape, np.uint8),
            "imagegoal": gymnasium.spaces.Box(0, 255, (size, size, 3), np.uint8),
        }
    )


def pick_device(pref: str = "auto", dist_ctx: Any = None) -> torch.device:
    """'auto' -> CUDA (this rank's local GPU) when present, else CPU; any other value is a
    torch device string. Nothing in the suite requires a GPU."""
    if pref == "auto":
        if torch.cuda.is_available():
            local = dist_ctx.local_rank if dist_ctx is not None else 0
            return torch.device("cuda", local)
        return torch.device("cpu")
    return torch.device(pref)


def _image_geometry(obs_space: gymnasium.spaces.Dict) -> tuple[tuple[int, int], int]:
    shape = tuple(obs_space["rgb"].shape)
    if len(shape) == 3:
        views, (h, w, c) = 1, shape
    elif len(shape) == 4:
        views, h, w, c = shape
    else:
        raise ValueError(f"rgb space must be (H, W, 3) or (V, H, W, 3), got {shape}")
    goal = tuple(obs_space["imagegoal"].shape)
    if c != 3 or goal != (h, w, 3):
        raise ValueError(f"rgb views {shape} and imagegoal {goal} must be RGB of one size")
    return (h, w), views


def build(
    name: str,
    variant: str,
    obs_space: gymnasium.spaces.Dict,
    action_space: gymnasium.spaces.Discrete,
    **overrides: Any,
) -> Policy:
    """Build agent ``name`` (baseline/tied/ef/mf/sf) in ``variant`` for the given spaces.

    Args:
        name: agent family.
        variant: a key of the family's variants (``default``, ``r50``, ``depth2``, ...).
        obs_space: ``rgb`` (H, W, 3) or (V, H, W, 3) and ``imagegoal`` (H, W, 3).
        action_space: ``Discrete(n)``; n sets the actor's width.
        **overrides: ``prev_action`` (bool, default True), ``memory`` (``gru``, default,
            or ``none``: feedforward), ``frames`` (views stacked as channels, default 1;
            early fusion only), ``device`` (default: CUDA when present), and per family
            ``backbone``, ``layers`` (mf), ``matcher`` and ``representation`` (sf).

    Raises:
        UnknownNameError: unknown family, variant or override.
    """
    if name not in VARIANTS:
        raise UnknownNameError("learned agent", name, VARIANTS)
    if variant not in VARIANTS[name]:
        raise UnknownNameError(f"variant of agent '{name}'", variant, VARIANTS[name])
    allowed = {"prev_action", "memory", "device", "frames", *_FUSION_OVERRIDES[name]}
    for key in overrides:
        if key not in allowed:
            raise UnknownNameError(f"override of agent '{name}'", key, allowed)
    prev_action = bool(overrides.pop("prev_action", True))
    memory = str(overrides.pop("memory", "gru"))
    device = overrides.pop("device", None)
    frames = int(overrides.pop("frames", 1))
    if frames != 1 and name not in FRAME_STACKS:
        raise ValueError(
            f"a stack of {frames} frames is built for {', '.join(FRAME_STACKS)} only, "
            f"not agent '{name}'"
        )
    image_hw, views = _image_geometry(obs_space)
    kwargs = {**VARIANTS[name][variant], **overrides, **({"frames": frames} if frames > 1 else {})}
    fusion = _FUSION[name](image_hw=image_hw, num_views=views, **kwargs)
    policy = Policy(fusion, int(action_space.n), prev_action=prev_action, memory=memory)
    return policy.to(pick_device("auto" if device is None else device))


def parameter_count(name: str, variant: str = "default") -> int:
    """Trainable parameters of ``name:variant`` for one 128x128 view and 4 actions."""
    policy = build(
        name,
        variant,
        nav_observation_space(),
        gymnasium.spaces.Discrete(NAV_NUM_ACTIONS),
        device="cpu",
    )
    return sum(p.numel() for p in policy.parameters() if p.requires_grad)


def sample_observation(obs_space: gymnasium.spaces.Dict, batch_size: int, *seed: object) -> Obs:
    """A batch of uniformly random uint8 observations for ``obs_space`` (tests, benchmarks).

    The numbers come from :func:`benchmark.core.seeding.rng` of ``seed``, so they are the same in
    every process.
    """
    gen = rng("sample_observation", *seed)
    return {
        key: torch.from_numpy(gen.integers(0, 256, (batch_size, *space.shape), dtype=np.uint8))
        for key, space in obs_space.items()
    }
