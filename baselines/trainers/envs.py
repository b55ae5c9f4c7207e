"""Training environments for the trainers: vectorised, seeded, headless; device choice.

Workers are subprocesses started with ``forkserver`` (``fork`` hangs once the parent has
rendered; REFERENCE.md 7), each with its own GL/Vulkan context. Autoreset is SAME_STEP:
the observation returned with ``done`` already belongs to the next episode and the
finished episode's ``info`` arrives under ``final_info``.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium
import numpy as np
import torch

from benchmark import config as config_mod
from benchmark.registry import TaskSpec
from benchmark.seeding import stable_seed


def pick_device(pref: str, dist_ctx: Any = None) -> torch.device:
    """'auto' -> CUDA (this rank's local GPU) when present, else CPU."""
    if pref == "auto":
        if torch.cuda.is_available():
            local = dist_ctx.local_rank if dist_ctx is not None else 0
            return torch.device("cuda", local)
        return torch.device("cpu")
    return torch.device(pref)


def env_kwargs(task: TaskSpec, cfg: config_mod.RunConfig, split: str) -> dict[str, Any]:
    """Constructor arguments of ``task``'s env for training on ``split``."""
    kwargs = dict(task.kwargs)
    kwargs.update(resolution=cfg.env.resolution, max_episode_steps=cfg.env.max_episode_steps)
    if task.renderer == "egl":  # navigation: procedural houses
        kwargs.update(dataset=cfg.env.train_dataset, split=split)
        if split == "train":
            kwargs.update(episodes_per_scene=cfg.env.train_episodes_per_scene)
    else:
        kwargs.update(split=split)
    return kwargs


def _make(gym_id: str, kwargs: dict[str, Any]) -> gymnasium.Env:
    return gymnasium.make(gym_id, **kwargs)


def make_vector_env(
    task: TaskSpec, cfg: config_mod.RunConfig, *, split: str, num_envs: int, rank: int = 0
) -> gymnasium.vector.VectorEnv:
    """``num_envs`` copies of the task in subprocesses (in-process when num_envs == 1)."""
    import functools

    kwargs = env_kwargs(task, cfg, split)
    fns = [functools.partial(_make, task.gym_id, kwargs) for _ in range(num_envs)]
    mode = gymnasium.vector.AutoresetMode.SAME_STEP
    in_process = num_envs == 1 or os.environ.get("FGBENCH_SYNC_VECTOR") == "1"
    if in_process:
        envs = gymnasium.vector.SyncVectorEnv(fns, autoreset_mode=mode)
    else:
        envs = gymnasium.vector.AsyncVectorEnv(fns, context="forkserver", autoreset_mode=mode)
    envs.reset(seed=stable_seed("train-envs", cfg.seed, rank))
    return envs


def episode_infos(infos: dict[str, Any], done: np.ndarray) -> list[dict[str, float]]:
    """The finished episodes' metrics out of a vector env's (SAME_STEP) info dict."""
    final = infos.get("final_info")
    if final is None or not np.any(done):
        return []
    out = []
    for i in np.flatnonzero(done):
        row = {}
        for key, values in final.items():
            if key.startswith("_"):
                continue
            present = final.get(f"_{key}")
            if present is not None and not present[i]:
                continue
            v = values[i]
            if np.isscalar(v) or (isinstance(v, np.ndarray) and v.ndim == 0):
                row[key] = float(v)
        out.append(row)
    return out
