"""Training environments for the trainers: vectorised, seeded, headless; device choice.

Workers are subprocesses (``tasks/vector.py``: ``forkserver``, never ``fork``, which hangs
once the parent has rendered), each with its own GL/Vulkan context. Autoreset is SameStep:
the observation returned with ``done`` already belongs to the next episode and the
finished episode's ``info`` arrives under ``final_info``.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium
import numpy as np

from benchmark.core import config as config_mod
from benchmark.core.registry import TaskSpec, load_entry_point
from benchmark.core.seeding import stable_seed
from tasks.contract import make, make_kwargs


def env_kwargs(task: TaskSpec, cfg: config_mod.RunConfig, split: str) -> dict[str, Any]:
    """Constructor arguments of ``task``'s env for training on ``split`` (the task
    contract's ``config_kwargs``: ``tasks/contract.py``)."""

    return make_kwargs(task, cfg, dataset=cfg.env.train_dataset, split=split, training=True)


def make_env(task: TaskSpec, cfg: config_mod.RunConfig, split: str = "train") -> gymnasium.Env:
    """One training env of ``task`` in this process (``tasks.contract.make``)."""

    return make(task, cfg, dataset=cfg.env.train_dataset, split=split, training=True)


def make_vector_env(
    task: TaskSpec, cfg: config_mod.RunConfig, *, split: str, num_envs: int, rank: int = 0
) -> gymnasium.vector.VectorEnv:
    """``num_envs`` copies of the task in subprocesses (in-process when num_envs == 1)."""
    from tasks.vector import make_vector_env as make

    kwargs = env_kwargs(task, cfg, split)
    env_cls = load_entry_point(task.entry_point)
    if hasattr(env_cls, "prepare"):  # e.g. generate episode files once, not per worker
        env_cls.prepare(workers=2, **kwargs)
    in_process = num_envs == 1 or os.environ.get("FGBENCH_SYNC_VECTOR") == "1"
    envs = make(
        task.name, num_envs, asynchronous=not in_process, autoreset_mode="SameStep", **kwargs
    )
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
            if not isinstance(values, np.ndarray):  # nested dicts (e.g. goal_camera)
                continue
            present = final.get(f"_{key}")
            if present is not None and not present[i]:
                continue
            v = values[i]
            if isinstance(v, int | float | np.integer | np.floating | np.bool_):
                row[key] = float(v)
        out.append(row)
    return out
