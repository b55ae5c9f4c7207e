"""DD-PPO: PPO over ``torch.distributed``; launch with ``torchrun``.

``torchrun --nproc_per_node=N -m benchmark run --task T --agent A --trainer ddppo`` starts
N processes; each steps ``ppo.num_envs`` environments, gradients are averaged every
mini-batch (NCCL on CUDA, gloo on CPU) and stragglers are preempted once ``ppo.sync_frac``
of the ranks have finished their rollout (:mod:`baselines.trainers.distributed`). Rank 0
alone writes the run record and checkpoints.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from baselines.trainers import ppo
from baselines.trainers.distributed import init_from_env, require_torchrun
from benchmark.core import config as config_mod


def train(cfg: config_mod.RunConfig, run: Any, *, progress: bool = True) -> Callable[[], Any]:
    require_torchrun()
    ctx = init_from_env()
    return ppo.train(cfg, run if ctx.is_main else None, progress=progress, dist_ctx=ctx)
