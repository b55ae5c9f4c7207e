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
from baselines.trainers.distributed import init_from_env, launched_by_torchrun
from benchmark.core import config as config_mod
from benchmark.core.errors import UsageError


def train(cfg: config_mod.RunConfig, run: Any, *, progress: bool = True) -> Callable[[], Any]:
    if not launched_by_torchrun():
        raise UsageError(
            "trainer 'ddppo' needs torchrun: torchrun --nproc_per_node=N -m benchmark run ... "
            "--trainer ddppo (or use --trainer ppo for one process)"
        )
    ctx = init_from_env()
    return ppo.train(cfg, run if ctx.is_main else None, progress=progress, dist_ctx=ctx)
