"""Soaks: long random-action runs of every task, checking invariants at every step.

``python -m benchmark soak`` drives each task's env (each navigation task on each dataset,
rearrange with random decisions) for many steps in one process and reports steps/s, the
process's resident memory at the start and the end (so that a leak shows as growth), and
the violations found (none expected):

* **free space** (navigation): after every step the agent stands where MiniWorld's own
  collision test allows it, and on a free cell of the occupancy grid (``tasks/geometry.py``:
  cells of 0.05 m whose centre clears the 0.2 m agent) or one next to it (the agent's
  exact position clears it; a neighbouring centre 0.035 m away may not);
* **metrics in range**: every finished episode's metrics (evaluation's, with the return)
  are finite, rates in [0, 1], ratios and counts >= 0, and its step count within the cap.

Random actions: uniform over the non-STOP actions, with STOP at probability ``stop_p``
(uniform STOP would end an episode every 4 steps and soak resets, not steps).
"""

from __future__ import annotations

import math
import os
import resource
import time
from dataclasses import dataclass
from typing import Any

from benchmark.core import config as c
from benchmark.core.registry import TASKS, load_builtins
from benchmark.core.seeding import rng
from tasks import contract

#: the soak matrix: (task, dataset, split) -- navigation on every dataset, rearrange's layouts
MATRIX = (
    ("imagenav", "houses", "val"),
    ("imagenav", "rooms", "val"),
    ("imagenav", "houses-large", "val"),
    ("imagenav", "houses-novel", "val"),
    ("imagenav-pano", "houses", "val"),
    ("imagenav-perturbed", "houses", "val"),
    ("rearrange", "tabletop", "val"),
)


@dataclass
class SoakResult:
    task: str
    dataset: str
    steps: int
    episodes: int
    seconds: float
    rss_start_mb: float
    rss_end_mb: float
    violations: list[str]
    off_component_steps: int = 0
    """Steps on free cells outside the grid's navigable (largest 4-connected) component:
    MiniWorld lets the agent through diagonal gaps that 4-connectivity cuts; there the
    agent's distance snaps to the field (``OccupancyGrid.distance``)."""
    off_component_ends: int = 0
    """Episodes that ended there."""

    @property
    def rate(self) -> float:
        return self.steps / max(self.seconds, 1e-9)

    def row(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "dataset": self.dataset,
            "steps": self.steps,
            "episodes": self.episodes,
            "steps_per_s": round(self.rate, 1),
            "rss_start_mb": round(self.rss_start_mb),
            "rss_end_mb": round(self.rss_end_mb),
            "rss_growth_mb": round(self.rss_end_mb - self.rss_start_mb),
            "off_component_steps": self.off_component_steps,
            "off_component_ends": self.off_component_ends,
            "violations": len(self.violations),
            "first_violation": self.violations[0] if self.violations else "",
        }


def rss_mb() -> float:
    """Resident memory of this process now (Linux ``/proc``), else its peak."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _env(task: str, dataset: str, split: str, resolution: int):

    load_builtins()
    spec = TASKS.get(task)
    cfg = c.RunConfig(task=task, agent="random", trainer="none", profile="smoke")
    cfg.env.resolution = resolution
    cls = TASKS.load(task)
    per_level = 50 if task != "rearrange" else 20
    plan = cls.eval_plan(dataset, split, per_level)
    return contract.make(spec, cfg, dataset=dataset, split=split, training=False, plan=plan), plan


def metric_problems(cls: type, info: dict[str, Any], cap: int) -> list[str]:
    """What is out of range in an episode's final ``info`` (by the task's METRICS kinds)."""
    out = []
    for m in cls.METRICS:
        if m.source != "info":
            continue
        value = info.get(m.name)
        if value is None or not math.isfinite(float(value)):
            out.append(f"{m.name}={value!r}")
        elif m.kind == "rate" and not 0.0 <= float(value) <= 1.0:
            out.append(f"{m.name}={value} outside [0, 1]")
        elif m.kind in ("ratio", "count") and float(value) < 0:
            out.append(f"{m.name}={value} < 0")
    steps = info.get("num_steps")
    if steps is not None and steps > cap:
        out.append(f"num_steps={steps} > cap {cap}")
    return out


def _position(env) -> tuple[str | None, bool]:
    """(why the agent's position is not free space or None, whether it is off the
    navigable component: free cells that the geodesic field does not reach)."""
    x, z, _ = env.agent_pose()
    if not env.is_free((x, z)):
        return f"MiniWorld collision at ({x:.2f}, {z:.2f})", False
    grid = env._grid
    i, j = grid.cell_of((x, z))
    near = [(a, b) for a in (i - 1, i, i + 1) for b in (j - 1, j, j + 1) if grid.in_bounds(a, b)]
    if not any(grid.free[a, b] for a, b in near):
        return f"no free grid cell at or next to ({x:.2f}, {z:.2f})", False
    return None, not any(grid.navigable[a, b] for a, b in near)


def soak(
    task: str,
    dataset: str,
    split: str = "val",
    steps: int = 100_000,
    *,
    resolution: int = 64,
    seed: int = 0,
    stop_p: float = 0.01,
    progress: bool = True,
) -> SoakResult:
    """``steps`` random-action steps of ``task`` on ``dataset/split`` in this process."""
    from tqdm import tqdm

    env, plan = _env(task, dataset, split, resolution)
    cls = type(env)
    navigation = hasattr(env, "agent_pose")
    cap = getattr(env, "max_episode_steps", None) or getattr(env, "max_decisions", 10**9)
    gen = rng("soak", task, dataset, split, seed)
    n_actions = int(env.action_space.n)
    violations: list[str] = []
    episodes, done, total, off_steps, off_ends = 0, True, 0.0, 0, 0
    bar = tqdm(
        total=steps,
        desc=f"soak {task} {dataset}",
        unit="step",
        disable=not progress,
        mininterval=2.0,
    )
    rss_start, start = None, time.perf_counter()
    try:
        for t in range(steps):
            if done:
                env.reset(
                    seed=int(gen.integers(2**31)),
                    options=plan[episodes % len(plan)].get("reset")
                    or {"episode_index": episodes % len(plan)},
                )
                if t == 0:
                    rss_start = rss_mb()  # after the first scene is built and rendered
            stop = gen.random() < stop_p
            action = 0 if stop else int(gen.integers(1, n_actions))
            if not navigation:  # rearrange: any decision, masked or not
                action = int(gen.integers(n_actions))
            _, reward, terminated, truncated, info = env.step(action)
            done, total = terminated or truncated, total + float(reward)
            off = False
            if navigation:  # free space, and whether the agent is off the navigable component
                why, off = _position(env)
                off_steps += off
                if why and len(violations) < 20:
                    violations.append(f"step {t}: {why}")
            if done:
                episodes += 1
                off_ends += off
                problems = metric_problems(cls, {**info, "return": total}, cap)  # as evaluation
                violations += [f"episode {episodes}: {p}" for p in problems]
                total = 0.0
            bar.update(1)
        seconds, rss_end = time.perf_counter() - start, rss_mb()
        bar.close()
    finally:
        env.close()
    return SoakResult(
        task,
        dataset,
        steps,
        episodes,
        seconds,
        rss_start or rss_end,
        rss_end,
        violations,
        off_steps,
        off_ends,
    )
