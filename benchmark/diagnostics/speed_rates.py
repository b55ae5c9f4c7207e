"""The rate primitives of the speed report (``benchmark/diagnostics/speed.py``): each times one of
the suite's own loops at a small size on the mini profile's config (see that module's
docstring for what each figure measures and against which limit)."""

from __future__ import annotations

import argparse
import copy
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmark.core import config as config_mod
from benchmark.core.registry import TASKS, load_entry_point, resolve_agent
from benchmark.core.seeding import rng, stable_seed
from benchmark.validation import resolve_config


def mini_config(task="imagenav", agent="ef", trainer=None, overrides: Sequence[str] = ()):
    """The mini profile's RunConfig as ``benchmark run`` resolves it (``overrides``: --set)."""

    args = dict(task=task, agent=agent, trainer=trainer, overrides=list(overrides))
    return resolve_config(argparse.Namespace(profile="mini", seed=0, **args))


class Ticks:
    """A loop's progress callbacks, as (seconds since this object was made, work so far);
    pass it as ``record``'s ``on_episode`` or ``evaluate``'s ``on_episodes``."""

    def __init__(self) -> None:
        self.start, self.marks = time.perf_counter(), []

    def __call__(self, *counts: int) -> None:  # record: (episodes, frames); evaluate: (episodes,)
        self.marks.append((time.perf_counter() - self.start, counts[-1]))
        self.counts = counts

    def steady(self, workers: int) -> tuple[float, float]:
        """(rate, overhead s). The rate runs from the ``workers``-th tick (by then each
        process, or each env of a lockstep recorder, has about finished its first item) to
        the last; the overhead is the time since this object was made beyond the work done
        at that rate (start-up, finish)."""
        if len(self.marks) <= workers:
            raise ValueError(f"{len(self.marks)} ticks from {workers} workers: too few to time")
        (t0, w0), (t1, w1) = self.marks[workers - 1], self.marks[-1]
        rate = (w1 - w0) / max(t1 - t0, 1e-9)
        return rate, time.perf_counter() - self.start - w1 / rate


def env_steps_per_s(cfg, resolution: int, steps: int) -> float:
    """Steps/s of the task's env alone in this process, built as the trainers build it
    (``env_kwargs`` of ``cfg``'s training split) at ``resolution``: random non-STOP actions
    (the env's ``dart_action``), resets included, the build and first reset not."""
    from baselines.trainers.envs import env_kwargs

    task = TASKS.get(cfg.task)
    kwargs = {**env_kwargs(task, cfg, "train"), "resolution": resolution}
    env_cls = load_entry_point(task.entry_point)
    env_cls.prepare(**kwargs)  # episode files, generated once if missing
    env, gen = env_cls(**kwargs), rng("speed-env", resolution)
    try:
        env.reset(seed=stable_seed("speed-env", resolution))
        start = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.dart_action(gen))
            if terminated or truncated:
                env.reset()
        return steps / (time.perf_counter() - start)
    finally:
        env.close()


def record_rate(cfg, root: Path, episodes: int, **record_kwargs: Any):
    """(frames/s, overhead s, frames per episode) of ``imitation.record`` of ``episodes``
    into ``root`` by ``cfg.il.record_workers`` recorders (``record_kwargs``: tag, noise,
    policy, ...). Short episodes mean more resets (and dataset episodes) per frame."""
    from baselines.trainers import imitation

    ticks = Ticks()
    imitation.record(cfg, root, episodes, progress=False, on_episode=ticks, **record_kwargs)
    from baselines.trainers.recorders import envs_per_recorder

    per = math.ceil(episodes / cfg.il.record_workers)
    envs = cfg.il.record_workers * envs_per_recorder(
        cfg, record_kwargs.get("policy") is not None, per
    )
    return (*ticks.steady(envs), ticks.counts[1] / ticks.counts[0])


def bc_step_rate(policy, obs_space, batch: int, lr: float, steps: int, setting=None) -> float:
    """Samples/s of the policy's own BC step on random uint8 frames: forward, cross-entropy,
    backward, gradient clipping and Adam, on a copy (what ``fit`` would reach if batching,
    augmentation and bookkeeping were free), computing as ``setting`` says (a
    ``baselines.compute.Compute``; default fp32). Untimed warm-up steps first (two: a
    compiled block compiles again for the backward's shapes)."""
    import torch
    import torch.nn.functional as F

    from baselines.agents import sample_observation
    from baselines.compute import Compute, clipped_step

    policy = copy.deepcopy(policy).train()
    setting = setting or Compute(policy.device)
    setting.prepare(policy)
    optimizer, device = torch.optim.Adam(policy.parameters(), lr=lr), policy.device
    scaler = setting.scaler()
    obs = {k: v[None].to(device) for k, v in sample_observation(obs_space, batch, "bc").items()}
    labels = torch.tensor(rng("speed-bc").integers(0, policy.num_actions, (1, batch)))
    labels = labels.to(device)
    prev, masks = torch.zeros_like(labels), torch.ones(1, batch, device=device)  # (T=1, B)

    def step() -> None:
        with setting.autocast():
            logits, _, _ = policy.sequence_forward(obs, policy.initial_hidden(batch), prev, masks)
        loss = F.cross_entropy(logits.float().flatten(0, 1), labels.flatten())
        optimizer.zero_grad(set_to_none=True)
        clipped_step(policy, optimizer, loss, 1.0, scaler)

    for _ in range(2 if setting.compile else 1):
        step()
    start = time.perf_counter()
    for _ in range(steps):
        step()
    return steps * batch / (time.perf_counter() - start)


def eval_rate(cfg, make_agent, workers: int, episodes: int) -> tuple[float, float, float]:
    """(episodes/s, overhead s, mean steps per episode) of ``evaluation.evaluate`` of
    ``episodes`` with ``workers`` processes (it hands them out in jobs of 4 episodes)."""
    from benchmark import evaluation

    per = {"eval.workers": workers, "eval.episodes_per_difficulty": episodes}
    ticks = Ticks()
    frame = evaluation.evaluate(
        config_mod.apply_overrides(cfg, per),
        TASKS.get(cfg.task),
        make_agent,
        progress=False,
        on_episodes=ticks,
    )
    return (*ticks.steady(workers), float(frame["num_steps"].mean()))


def rearrange_env_rate(cfg, episodes: int, tag: str = "demos") -> float:
    """Decisions/s of the rearrange env alone in this process, over the episodes and the
    decisions that ``record(cfg, ..., episodes, tag=tag, noise=il.demo_noise)`` takes with
    one recorder (same seeds; the oracle's label, DART's random one with that noise), from
    the end of the first episode (the env's first renders) to the last."""
    from baselines.trainers.envs import make_env

    task = TASKS.get(cfg.task)
    env = make_env(task, cfg)
    base, noise, decisions, start = env.unwrapped, cfg.il.demo_noise, 0, 0.0
    try:
        for ep in range(episodes):
            env.reset(seed=stable_seed("demo", cfg.seed, tag, ep))
            mix, done = rng("dagger-mix", cfg.seed, tag, ep), False
            while not done:
                act = base.oracle_action()
                if noise > 0 and mix.random() < noise:  # as imitation.record draws it
                    act = base.dart_action(mix)
                _, _, terminated, truncated, _ = env.step(act)
                done, decisions = terminated or truncated, decisions + (ep > 0)
            start = start or time.perf_counter()
        return decisions / (time.perf_counter() - start)
    finally:
        env.close()


def ppo_model_bound(cfg, steps: int) -> float:
    """Env steps/s PPO could reach if only its model cost time: per step, one rollout
    forward at batch ``num_envs`` (per env) and ``ppo_epoch`` BC-style training steps (per
    sample, at the minibatch's size), for the policy PPO builds (GRU, previous action), in
    the config's compute setting (``train.precision``, ...)."""
    import torch

    from baselines import compute
    from baselines.agents import build, sample_observation
    from baselines.trainers.envs import make_env

    task, p = TASKS.get(cfg.task), cfg.ppo
    env = make_env(task, cfg)
    spaces = (env.observation_space, env.action_space)
    env.close()
    spec, variant = resolve_agent(cfg.agent)
    setting = compute.from_config(cfg, "cpu")
    policy = build(spec.name, variant, *spaces, device="cpu").eval()
    n = p.num_envs
    obs = sample_observation(spaces[0], n, "ppo-bound")
    hidden, prev = policy.initial_hidden(n), torch.zeros(n, dtype=torch.long)
    masks = torch.ones(n)
    batch = max(p.num_steps * n // p.num_mini_batch, 1)
    train = bc_step_rate(policy, spaces[0], batch, p.lr, max(steps // 10, 2), setting)
    setting.prepare(policy)
    with torch.no_grad(), setting.autocast():
        policy.act(obs, hidden, prev, masks)
        start = time.perf_counter()
        for _ in range(steps):
            policy.act(obs, hidden, prev, masks)
    forward = steps * n / (time.perf_counter() - start)
    return 1.0 / (1.0 / forward + p.ppo_epoch / train)


def ppo_rate(cfg, root: Path) -> tuple[float, float]:
    """(env steps/s, overhead s) of ``ppo.train_policy`` recording a run under ``root``; the
    rate from its curve's ``fps`` between its first and last update (needs
    ``train.log_interval`` 1 and 2 updates or more)."""
    import pandas as pd

    from baselines.trainers import ppo
    from benchmark.core.runs import Run, release_lock

    run, start = Run.open(cfg, root=root), time.perf_counter()
    try:
        ppo.train_policy(cfg, run, progress=False)
    finally:
        release_lock(run.path)
    wall = time.perf_counter() - start
    curve = pd.read_csv(run.path / "curve.csv")
    first, last = curve.iloc[0], curve.iloc[-1]
    seconds = last["step"] / last["fps"] - first["step"] / first["fps"]  # fps = step / time
    rate = float((last["step"] - first["step"]) / seconds)
    return rate, wall - float(last["step"]) / rate
