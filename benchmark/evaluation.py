"""Evaluate an agent on a task's evaluation splits: one row per episode.

The task contract (``tasks/contract.py``) says what to evaluate: ``eval_plan(dataset,
split, per_level)`` lists the episodes (navigation: ``tasks.episodes.eval_episodes``,
generated deterministically if missing, ``cfg.eval.episodes_per_difficulty`` per
difficulty), each with its ``reset`` options; the env is built by ``contract.make`` as for
training; ``METRICS`` are the columns of a row, copied from the last ``info`` of the
episode (or from its plan entry) and typed by their kind. Each episode is
reset with the seed ``stable_seed(cfg.seed, task, dataset, split, episode_id)``, so rows do
not depend on the order episodes run in or on the number of workers: episodes are run
grouped by scene (a scene switch rebuilds the MiniWorld world) and put back in order.
"""

from __future__ import annotations

import inspect
import multiprocessing as mp
import pickle
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import pandas as pd

from benchmark.core.config import CONTROLS, RunConfig
from benchmark.core.errors import UnknownNameError, UsageError
from benchmark.core.registry import TaskSpec, load_entry_point
from benchmark.core.seeding import stable_seed
from tasks import contract


class TaskRef(NamedTuple):
    """What workers need of a ``TaskSpec`` (whose kwargs mappingproxy does not pickle)."""

    name: str
    entry_point: str
    kwargs: dict


def eval_splits(cfg: RunConfig, task_spec: TaskSpec) -> list[tuple[str, str]]:
    """(dataset, split) pairs: ``cfg.eval.splits`` ("dataset/split") or the task's."""
    if cfg.eval.splits:
        out = []
        for item in cfg.eval.splits:
            name, sep, split = item.partition("/")
            if not sep:
                raise UsageError(f"eval.splits entries look like 'dataset/split', got '{item}'")
            out.append((name, split))
        return out
    return list(task_spec.eval_splits)


def episode_plan(cfg: RunConfig, task_spec: TaskSpec, dataset: str, split: str) -> list[dict]:
    """The episodes :func:`evaluate` runs on ``dataset/split`` under ``cfg``."""
    return _plan(cfg, task_spec.entry_point, dataset, split)


def make_eval_env(cfg: RunConfig, task_spec: TaskSpec, dataset: str, split: str, plan: list):
    """The evaluation env of ``task_spec`` for ``plan`` (as :func:`evaluate` builds it)."""
    task = TaskRef(task_spec.name, task_spec.entry_point, dict(task_spec.kwargs))
    return _make_env(cfg, task, dataset, split, plan)


def check_spaces(cfg: RunConfig, task_spec: TaskSpec, spaces: tuple, *, source: str) -> None:
    """Raise (one line) unless ``task_spec``'s evaluation env under ``cfg`` gives the
    observation and action spaces ``spaces`` that a policy (of run ``source``) was built for."""
    dataset, split = eval_splits(cfg, task_spec)[0]
    plan = episode_plan(cfg, task_spec, dataset, split)
    env = make_eval_env(cfg, task_spec, dataset, split, plan)
    try:
        got = (env.observation_space, env.action_space)
    finally:
        env.close()
    for what, trained, here in zip(("observation", "action"), spaces, got, strict=True):
        if trained != here:
            raise UsageError(
                f"run {source} was trained on the {what} space {trained}; task "
                f"'{task_spec.name}' gives {here}: evaluate it on a task with the "
                "same spaces"
            )


def run_episode(
    env: Any, agent: Any, index: int, seed: int, options=None, goal=None, observe=None
) -> dict[str, Any]:
    """Roll out episode ``index`` of ``env``; returns the end-of-episode info plus return.
    ``goal``, if given, replaces the agent's ``imagegoal`` (the shuffled-goal control).
    ``observe(obs, action, info)``, if given, sees each observation with the action taken
    on it, and the last one with ``None`` (``benchmark videos``)."""
    obs, info = env.reset(seed=seed, options=options or {"episode_index": index})
    agent.reset(env.unwrapped, seed)
    total, done = 0.0, False
    while not done:
        if goal is not None:
            obs = {**obs, "imagegoal": goal}
        action = agent.act(obs, info)
        if observe is not None:
            observe(obs, action, info)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        done = terminated or truncated
    if observe is not None:
        observe(obs if goal is None else {**obs, "imagegoal": goal}, None, info)
    return {**info, "return": total}


_WORKER: dict[str, Any] = {}


def _plan(cfg: RunConfig, entry_point: str, dataset: str, split: str) -> list[dict]:
    cls = load_entry_point(entry_point)
    per = cfg.eval.episodes_per_difficulty
    if not cfg.eval.difficulties:
        return cls.eval_plan(dataset, split, per)
    if "difficulties" not in inspect.signature(cls.eval_plan).parameters:
        raise UsageError(
            f"eval.difficulties={','.join(cfg.eval.difficulties)} applies to navigation tasks "
            f"only; this task's evaluation has no difficulty bins"
        )
    return cls.eval_plan(dataset, split, per, difficulties=cfg.eval.difficulties)


def shuffled_goals(cfg: RunConfig, task: TaskRef, dataset: str, split: str, plan) -> list:
    """The shuffled-goal control's goal image for each episode of ``plan``: the goal of
    the episode half the list away, moved on until it comes from another scene (so the
    donor goal never shows the episode's own scene). Deterministic from the plan alone."""
    n = len(plan)
    donors = []
    for i, ep in enumerate(plan):
        j = next(
            (
                (i + n // 2 + k) % n
                for k in range(n)
                if plan[(i + n // 2 + k) % n]["scene_id"] != ep["scene_id"]
            ),
            (i + 1) % n,
        )
        donors.append(j)
    env = _make_env(cfg, task, dataset, split, plan)
    goals: dict[int, Any] = {}
    try:  # render each donor once, grouped by scene (a scene switch rebuilds the world)
        for j in sorted(set(donors), key=lambda j: (plan[j]["scene_id"], j)):
            obs, _ = env.reset(seed=0, options=plan[j].get("reset") or {"episode_index": j})
            goals[j] = obs["imagegoal"].copy()
    finally:
        env.close()
    return [goals[j] for j in donors]


def _make_env(cfg: RunConfig, task: TaskRef, dataset: str, split: str, episodes):
    return contract.make(task, cfg, dataset=dataset, split=split, training=False, plan=episodes)


def _run_jobs(state: dict, cfg, task: TaskRef, make_agent, jobs) -> list[dict]:
    """Run (dataset, split, index, seed) jobs, keeping one env per split in ``state``."""
    rows = []
    for dataset, split, index, seed, goal in jobs:
        key = (dataset, split)
        if key not in state:
            for old in [k for k in state if isinstance(k, tuple)]:
                state.pop(old).close()
            state.pop("plan", None)
            state["plan"] = _plan(cfg, task.entry_point, dataset, split)
            state[key] = _make_env(cfg, task, dataset, split, state["plan"])
        if "agent" not in state:
            state["agent"] = make_agent()
        options = state["plan"][index].get("reset")
        info = run_episode(state[key], state["agent"], index, seed, options, goal)
        rows.append({**info, "_key": (dataset, split, index), "seed": seed})
    return rows


def _worker_init(cfg, task: TaskRef, make_agent) -> None:
    import torch

    torch.set_num_threads(1)  # the workers share the cores: no oversubscription
    _WORKER.update(cfg=cfg, task=task, make_agent=make_agent, state={})


def _worker_run(jobs) -> list[dict]:
    w = _WORKER
    return _run_jobs(w["state"], w["cfg"], w["task"], w["make_agent"], jobs)


def schedule(
    jobs: list[tuple], scene_of: Callable[[tuple], str], workers: int, size: int = 4
) -> list[list[tuple]]:
    """The batches of ``jobs`` (``(dataset, split, index, ...)``) in the order they are
    handed out. Jobs are sorted by (dataset, split, scene, index), since a scene switch
    rebuilds the world (~0.2-1 s), and cut into batches of ``size``. With k > 1 workers
    the sorted list is cut into k contiguous parts whose batches are interleaved, so a
    worker that takes the next free batch mostly stays within one part and switches
    scenes rarely. Every job is in exactly one batch."""
    order = sorted(jobs, key=lambda j: (j[0], j[1], scene_of(j), j[2]))
    batches = [order[i : i + size] for i in range(0, len(order), size)]
    if workers <= 1 or len(batches) <= 1:
        return batches
    per = -(-len(batches) // workers)
    parts = [[j for b in batches[i : i + per] for j in b] for i in range(0, len(batches), per)]
    small = [[p[i : i + size] for i in range(0, len(p), size)] for p in parts]
    shortest = min(len(s) for s in small)
    interleaved = [b for group in zip(*small, strict=False) for b in group]
    return interleaved + [b for s in small for b in s[shortest:]]


def evaluate(
    cfg: RunConfig,
    task_spec: TaskSpec,
    make_agent: Callable[[], Any],
    *,
    progress: bool = True,
    control: str = "",
    on_episodes: Callable[[int], None] | None = None,
) -> pd.DataFrame:
    """Evaluate agents from ``make_agent`` on the task's evaluation splits.

    Args:
        cfg: the run config (``env.resolution``, ``env.eval_max_episode_steps``,
            ``eval.episodes_per_difficulty``, ``eval.workers``, ``eval.splits``, ``seed``).
        task_spec: the task (its entry point is built with dataset/split/episodes kwargs).
        make_agent: builds one agent (``baselines.reference.Agent`` protocol) per worker;
            it must be picklable (a top-level function or ``functools.partial``) when
            ``cfg.eval.workers > 1``, else evaluation falls back to one process.
        progress: show a tqdm bar with rate, ETA and the running success rate.
        control: ``""`` (the agent as it is) or one of :data:`CONTROLS`, written into the
            rows' ``control`` column; the episodes and seeds are the same either way.
        on_episodes: called with the number of episodes done each time a batch of them
            comes back (``benchmark/diagnostics/speed.py`` times evaluation by it).

    Returns:
        One row per episode (columns ``tasks.contract.columns`` of the task), ordered by
        split, difficulty and episode; identical for the same ``cfg`` whatever the number
        of workers.
    """
    from tqdm import tqdm

    task = TaskRef(task_spec.name, task_spec.entry_point, dict(task_spec.kwargs))
    if control and control not in CONTROLS:
        raise UnknownNameError("control", control, CONTROLS, where="in eval.controls")
    jobs, meta = [], {}
    for dataset, split in eval_splits(cfg, task_spec):
        eps = _plan(cfg, task_spec.entry_point, dataset, split)
        goals = shuffled_goals(cfg, task, dataset, split, eps) if control else [None] * len(eps)
        for index, ep in enumerate(eps):
            seed = stable_seed(cfg.seed, task_spec.name, dataset, split, ep["episode_id"])
            jobs.append((dataset, split, index, seed, goals[index]))
            meta[(dataset, split, index)] = (ep, len(jobs) - 1)
    workers = max(1, int(cfg.eval.workers))
    if workers > 1:
        try:
            pickle.dumps(make_agent)
        except (pickle.PicklingError, AttributeError, TypeError):
            warnings.warn("make_agent is not picklable: evaluating in one process", stacklevel=2)
            workers = 1
    batches = schedule(jobs, lambda j: meta[j[:3]][0]["scene_id"], workers)
    desc = f"eval {task_spec.name}" + (f" ({control})" if control else "")
    bar = tqdm(total=len(jobs), desc=desc, unit="ep", disable=not progress)
    rows, successes = [], 0.0

    def _collect(batch):
        nonlocal successes
        rows.extend(batch)
        successes += sum(r["success"] for r in batch)
        bar.update(len(batch))
        bar.set_postfix(SR=f"{successes / len(rows):.3f}")
        if on_episodes is not None:
            on_episodes(len(rows))

    if workers == 1:
        state: dict = {}
        try:
            for batch in batches:
                _collect(_run_jobs(state, cfg, task, make_agent, batch))
        finally:
            for key in [k for k in state if isinstance(k, tuple)]:
                state[key].close()
    else:
        ctx = mp.get_context("forkserver")  # fork hangs after rendering (docs/reference.md §7)
        with ctx.Pool(workers, _worker_init, (cfg, task, make_agent)) as pool:
            for batch in pool.imap_unordered(_worker_run, batches):
                _collect(batch)
    bar.close()
    by_key = {r["_key"]: r for r in rows}
    cls = load_entry_point(task_spec.entry_point)
    out = []
    for dataset, split, index, seed, _ in jobs:
        ep, _ = meta[(dataset, split, index)]
        r = by_key[(dataset, split, index)]
        row = {
            "task": task_spec.name,
            "dataset": dataset,
            "split": split,
            "difficulty": ep["info"]["difficulty"],
            "episode_id": ep["episode_id"],
            "scene_id": ep["scene_id"],
            "control": control,
        }
        for m in cls.METRICS:
            v = (ep["info"] if m.source == "plan" else r).get(m.name, float("nan"))
            row[m.name] = int(v) if m.kind == "count" else float(v)
        row["seed"] = int(seed)
        out.append(row)
    return pd.DataFrame(out, columns=contract.columns(cls))


def evaluate_with_controls(
    cfg: RunConfig,
    task_spec: TaskSpec,
    make_agent: Callable[[], Any],
    *,
    controls: tuple[str, ...] = (),
    progress: bool = True,
) -> pd.DataFrame:
    """:func:`evaluate`, then each control (e.g. ``shuffled-goal``) on the same episodes:
    the rows ``benchmark run`` records for a learned agent."""
    import pandas as pd

    parts = [evaluate(cfg, task_spec, make_agent, progress=progress)]
    parts += [evaluate(cfg, task_spec, make_agent, control=c, progress=progress) for c in controls]
    return pd.concat(parts, ignore_index=True)
