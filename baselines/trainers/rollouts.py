"""DAgger's rollouts in one recorder process: ``k`` envs stepped in lockstep, one batched
policy forward per step (``baselines.policy_agent.BatchActor``).

A policy forward at batch 1 costs several env steps on one CPU thread (EF at 64x64: ~4x
an env step), so a recorder that drives one env at a time runs at a fraction of the
env's rate; at batch 4 the per-sample forward cost drops ~2.5x (``python -m benchmark
speed --only dagger`` reports the rate). Each slot takes the next episode of the shard
when its episode ends; finished episodes are written to the dataset in episode order,
so the dataset does not depend on ``k`` or on episode lengths (the episodes themselves
match a one-env recorder's up to the batched pass's float rounding: every random draw
is seeded per episode).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from baselines.policy_agent import BatchActor
from baselines.reference import OracleAgent
from baselines.trainers import demos as demo_io
from benchmark.core.seeding import rng, stable_seed

#: Envs per recorder process for policy rollouts (the forward's batch).
ENVS_PER_RECORDER = 4


def record_policy_episodes(
    cfg: Any,
    make_env: Any,
    writer: demo_io.DemoWriter,
    tag: str,
    indices: list[int],
    policy: Any,
    beta: float,
    noise: float,
    logit_offset: Any = None,
    k: int = ENVS_PER_RECORDER,
) -> Iterator[tuple[int, float]]:
    """Roll out episodes ``indices`` with the beta-mixture of ``policy`` and the oracle
    (the oracle labels every state; with probability ``noise`` a step executes the task's
    ``dart_action``) in ``k`` envs from ``make_env()``; yields (frames, success) per
    episode, in episode order, as they are written to ``writer``."""
    indices = list(indices)
    k = max(1, min(k, len(indices)))
    envs = [make_env() for _ in range(k)]
    try:
        actor = BatchActor(policy, k, seed=cfg.seed, logit_offset=logit_offset)
        oracles = [OracleAgent() for _ in range(k)]
        slots: list[dict[str, Any] | None] = [None] * k
        queue, finished, written = iter(indices), {}, 0

        def start(i: int) -> None:
            ep = next(queue, None)
            if ep is None:
                slots[i] = None
                return
            seed = stable_seed("demo", cfg.seed, tag, ep)
            obs, info = envs[i].reset(seed=seed)
            oracles[i].reset(envs[i].unwrapped, seed)
            actor.reset(i, seed)
            slots[i] = {"ep": ep, "obs": obs, "info": info, "frames": [],
                        "mix": rng("dagger-mix", cfg.seed, tag, ep)}  # fmt: skip

        for i in range(k):
            start(i)
        while any(s is not None for s in slots):
            live = [s if s is not None else _idle(slots) for s in slots]
            proposals = actor.act([s["obs"] for s in live], [s["info"] for s in live])
            for i, slot in enumerate(slots):
                if slot is None:
                    continue
                label = oracles[i].act(slot["obs"], slot["info"])
                act = label if slot["mix"].random() < beta else proposals[i]
                if noise > 0 and slot["mix"].random() < noise:  # DART: the task's random action
                    act = envs[i].unwrapped.dart_action(slot["mix"])
                actor.executed(i, act)
                slot["frames"].append((slot["obs"], label, act))
                obs, _, term, trunc, info = envs[i].step(act)
                slot["obs"], slot["info"] = obs, info
                if term or trunc:
                    finished[slot["ep"]] = (slot["frames"], float(info.get("success", 0.0)))
                    start(i)
            while written < len(indices) and indices[written] in finished:
                frames, success = finished.pop(indices[written])
                for obs, label, act in frames:
                    writer.add(obs, label, act, cfg.task)
                writer.end_episode()
                written += 1
                yield len(frames), success
    finally:
        for env in envs:
            env.close()


def _idle(slots: list[dict[str, Any] | None]) -> dict[str, Any]:
    """A stand-in input for a slot without an episode (its action is ignored)."""
    return next(s for s in slots if s is not None)
