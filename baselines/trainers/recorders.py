"""Recorder processes of :func:`baselines.trainers.imitation.record`: envs in lockstep.

One recorder steps ``il.record_envs`` envs together when a policy acts, so that a DAgger
rollout asks the policy once per step for all of them (oracle demos step one env: the
oracle has nothing to batch): a batched forward costs little more than one
(docs/performance.md, "Recording"; the rollout rates are the ``dagger`` rows of
``python -m benchmark speed``). Each episode keeps everything that made it sequential: its seed,
the episode a single env would have drawn for it (an env with a stateful episode
iterator, such as ImageNav's scene blocks, draws every episode on the first env, in
order: ``draw_episode_index``), its oracle, its DAgger-mixture and DART generator
(``dagger-mix``), and the policy's sampling generator (seeded per episode as
:class:`baselines.policy_agent.PolicyAgent` seeds it). Finished episodes are written in
the order of their indices, whichever env finished first, so the dataset has the same
episodes in the same order for any number of envs (a policy's actions may still differ
where a batched forward rounds differently).

Each env runs whole **scene blocks** (the consecutive episodes drawn from one scene): a
scene switch costs an env about ten same-scene resets of house building
(docs/performance.md, "Recording"), so handing out episodes round robin made every env switch
scene at nearly every episode. An env whose block is done takes the next block (or waits
while more than ``HELD_BYTES`` of finished episodes wait for a lower index); at the end,
an idle env takes half of the largest block left.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from baselines import compute
from baselines.policy_agent import BatchPolicyAgent
from baselines.reference import OracleAgent
from baselines.trainers import demos as demo_io
from baselines.trainers.envs import make_env
from benchmark.core.config import EXPERTS
from benchmark.core.errors import UsageError
from benchmark.core.registry import TASKS, load_builtins, resolve_agent
from benchmark.core.seeding import rng, stable_seed


def drain(queue, procs):
    """Yield the recorders' (frames, success) items until each has said it is done; a
    recorder's error is raised here, a recorder that died silently too."""
    import queue as queue_mod

    finished = 0
    while finished < len(procs):
        try:
            item = queue.get(timeout=5.0)
        except queue_mod.Empty:
            dead = [p for p in procs if not p.is_alive() and p.exitcode != 0]
            if dead:
                raise RuntimeError(f"a demo recorder died (exit code {dead[0].exitcode})") from None
            continue
        if item is None:
            finished += 1
        elif isinstance(item, tuple) and item and item[0] == "error":
            _, usage, message, trace = item
            if usage:  # bad input stays a one-line error, as with one recorder
                raise UsageError(message)
            raise RuntimeError(f"a demo recorder failed:\n{trace}")
        else:
            yield item


def record_shard_queued(queue, *job) -> None:
    """A recorder process: one torch thread (k recorders share the cores)."""
    import traceback

    torch.set_num_threads(1)
    try:
        for item in record_shard(*job):
            queue.put(item)
        queue.put(None)
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which raises it
        queue.put(("error", isinstance(err, UsageError), str(err), traceback.format_exc()))


HELD_BYTES = 2**30
"""Finished episodes a lockstep recorder may hold for writing in index order (bytes of
views and goals) before an idle env waits instead of starting a new scene block."""


def envs_per_recorder(cfg, policy_acts: bool, episodes: int) -> int:
    """How many envs a recorder of ``episodes`` steps in lockstep: ``il.record_envs`` when a
    policy acts, one for oracle demos (the oracle has nothing to batch)."""
    return max(1, min(cfg.il.record_envs if policy_acts else 1, episodes))


class _Episode:
    """One env's episode in progress: its generators, oracle, latest step and frames."""

    def __init__(
        self, order: int, env: Any, cfg: Any, tag: str, ep: int, index: int | None, agent, slot: int
    ):
        self.order, self.frames = order, []
        seed = stable_seed("demo", cfg.seed, tag, ep)
        self.mix = rng("dagger-mix", cfg.seed, tag, ep)
        options = {"episode_index": index} if index is not None else None
        self.obs, self.info = env.reset(seed=seed, options=options)
        self.oracle = OracleAgent(search=EXPERTS[cfg.il.expert])
        self.oracle.reset(env.unwrapped, seed)
        if agent is not None:
            agent.reset(slot, seed)


def scene_blocks(planner: Any, cfg: Any, tag: str, indices) -> list[list[tuple]]:
    """The episodes ``indices`` as (order, episode number, episode index) in runs that share
    a scene, as one env would draw them in order (``draw_episode_index`` on ``planner``);
    an env without an episode iterator (rearrange) gives one episode per run."""
    draw = getattr(planner, "draw_episode_index", None)
    blocks: list[list[tuple]] = []
    last = None
    for order, ep in enumerate(indices):
        index = draw(stable_seed("demo", cfg.seed, tag, ep)) if draw is not None else None
        scene = planner.episodes[index]["scene_id"] if index is not None else ("ep", order)
        if not blocks or scene != last:
            blocks.append([])
        blocks[-1].append((order, ep, index))
        last = scene
    return blocks


def record_shard(
    cfg, root: Path, tag: str, indices, learner, beta: float, noise: float
) -> Iterator[tuple[int, float]]:
    """Record the episodes ``indices`` into the dataset at ``root``; yields (frames,
    success) per episode, in index order. ``learner`` = (agent, state_dict, build spec,
    logit offset) or None (oracle demos)."""

    load_builtins()  # a fresh recorder process has an empty registry
    task = TASKS.get(cfg.task)
    indices = list(indices)
    envs: list = []
    try:
        for _ in range(envs_per_recorder(cfg, learner is not None, len(indices))):
            envs.append(make_env(task, cfg))
        yield from _record(cfg, root, tag, indices, learner, beta, noise, envs)
    finally:
        for env in envs:
            env.close()


def _record(cfg, root, tag, indices, learner, beta, noise, envs):
    from baselines.agents import build

    agent = None
    if learner is not None:
        spec, variant = resolve_agent(learner[0])
        spaces, kwargs = learner[2]
        policy = build(spec.name, variant, *spaces, **{**kwargs, "device": "cpu"})
        policy.load_state_dict(learner[1])
        setting = compute.for_recorders(cfg)
        agent = BatchPolicyAgent(
            setting.prepare(policy),
            len(envs),
            deterministic=False,
            seed=cfg.seed,
            logit_offset=learner[3],
            compute=setting,
        )
    space = envs[0].observation_space
    writer = demo_io.DemoWriter(
        root, f"fgbench/{cfg.task}-{tag}", space["rgb"].shape, space["imagegoal"].shape
    )
    # The task's own noise (``dart_action``), else a random non-first action.
    n_actions = int(envs[0].action_space.n)

    def dart(env, gen) -> int:
        task_noise = getattr(env.unwrapped, "dart_action", None)
        return int(task_noise(gen)) if task_noise is not None else int(gen.integers(1, n_actions))

    blocks = deque(scene_blocks(envs[0].unwrapped, cfg, tag, indices))
    own: list[deque] = [deque() for _ in envs]  # each env's block in progress
    frame_bytes = sum(int(np.prod(space[k].shape)) for k in ("rgb", "imagegoal"))
    held = [0]  # frames of finished episodes waiting for a lower index to be written

    def start(slot: int, force: bool = False) -> _Episode | None:
        """The slot's next episode; None when there is none, or (unless ``force``) while
        the finished episodes held for ordered writing exceed ``HELD_BYTES``."""
        if not own[slot]:
            if blocks and (force or held[0] * frame_bytes < HELD_BYTES):
                own[slot] = deque(blocks.popleft())
            elif not blocks:  # the end: half of the largest block left, from its back
                donor = max(own, key=len)
                for _ in range((len(donor) + 1) // 2):
                    own[slot].appendleft(donor.pop())
        if not own[slot]:
            return None
        order, ep, index = own[slot].popleft()
        return _Episode(order, envs[slot], cfg, tag, ep, index, agent, slot)

    try:
        running: list[_Episode | None] = [None] * len(envs)
        done: dict[int, tuple[list, float]] = {}
        written = 0
        while True:
            running = [e if e is not None else start(s) for s, e in enumerate(running)]
            if all(e is None for e in running) and (blocks or any(own)):
                running[0] = start(0, force=True)  # every env idle: the budget cannot be met
            if all(e is None for e in running):
                break
            active = [s for s, e in enumerate(running) if e is not None]
            labels = [running[s].oracle.act(running[s].obs, running[s].info) for s in active]
            proposals = labels
            if agent is not None:
                obs, infos = [running[s].obs for s in active], [running[s].info for s in active]
                proposals = agent.act(active, obs, infos)
            for s, label, proposal in zip(active, labels, proposals, strict=True):
                e, act = running[s], label
                if agent is not None:
                    act = label if e.mix.random() < beta else proposal
                if noise > 0 and e.mix.random() < noise:  # DART: the task's random action
                    act = dart(envs[s], e.mix)
                if agent is not None:
                    agent.executed(s, act)
                e.frames.append(({k: np.array(v) for k, v in e.obs.items()}, label, act))
                e.obs, _, term, trunc, e.info = envs[s].step(act)
                if term or trunc:
                    done[e.order] = (e.frames, float(e.info.get("success", 0.0)))
                    held[0] += len(e.frames)
                    running[s] = None  # the next one starts at the top of the loop
            while written in done:  # write in index order
                frames, success = done.pop(written)
                held[0] -= len(frames)
                for obs, label, act in frames:
                    writer.add(obs, label, act, cfg.task)
                writer.end_episode()
                written += 1
                yield len(frames), success
        writer.finalize()
    except BaseException:
        writer.abandon()
        raise
