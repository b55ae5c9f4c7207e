"""Episode videos of a recorded run (``benchmark videos``): watch what an agent does.

A clip replays one of the run's evaluation episodes (the same episode, per-episode seed,
decoding and goal as its record: ``benchmark.evaluation.run_episode``) with the run's
agent (its ``checkpoint.pt``, or the shipped model ``results/models/<run id>/``; reference
agents need neither) and draws, per step, the observation beside the goal image and, for
navigation, the path so far on a top-down map of the scene's walls (start blue, goal
green, the agent red with its heading); for rearrangement the table camera beside the
goal. The caption gives the step, the action and, on the last frame, the outcome.

Each clip is checked against the record: ``index.json`` beside the clips says, per clip,
whether the replay reached the recorded outcome (success and steps), and which command and
commit made them. Navigation replays
exactly; rearrangement's physics carries float noise (``benchmark/replay.py``).

Clips are H.264 MP4 (PyAV's bundled FFmpeg, yuv420p: plays in browsers), 5 frames/s
(rearrangement: 2 decisions/s).
"""

from __future__ import annotations

import functools
import itertools
import json
import os
import shlex
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmark.core import config as config_mod
from benchmark.core import runs
from benchmark.core.atomic import atomic_write_bytes
from benchmark.core.errors import UsageError
from benchmark.core.progress import Progress
from benchmark.core.registry import AGENTS, TASKS, resolve_agent
from tasks.episodes import scene_walls

KINDS = ("success", "failure")
PANEL = 192  # px: the height of each picture in a frame
CAPTION = 28  # px
FPS = 5  # navigation steps per second of video; rearrangement: 2 decisions
#: An episode's length column: navigation's steps, rearrangement's decisions.
LENGTHS = ("num_steps", "num_decisions")


@dataclass(frozen=True)
class Clip:
    file: str
    dataset: str
    split: str
    episode_id: str
    control: str
    kind: str
    """``success`` or ``failure``: what the record says the episode was."""
    recorded_success: float
    recorded_steps: int
    """Its length as recorded: steps (navigation) or decisions (rearrangement)."""
    replayed_success: float
    replayed_steps: int

    @property
    def same_outcome(self) -> bool:
        return (self.recorded_success, self.recorded_steps) == (
            self.replayed_success,
            self.replayed_steps,
        )


def agent_factory(run_dir: Path, cfg: config_mod.RunConfig, model: Path | None = None):
    """What acts in the clips: the run's checkpoint, else its shipped model, else (for a
    reference agent) the agent itself. A learned run with neither is a one-line error."""
    from baselines.policy_agent import decoding

    spec, _ = resolve_agent(cfg.agent)
    if not spec.trainable:
        return functools.partial(AGENTS.load(spec.name), seed=cfg.seed)
    ckpt = run_dir / "checkpoint.pt"
    if model is None and ckpt.exists():
        from baselines.policy_agent import load_agent

        return functools.partial(load_agent, str(ckpt), seed=cfg.seed, **decoding(cfg))
    model = model or run_dir.parents[1] / "models" / run_dir.name
    if not (model / "config.json").exists():
        raise UsageError(
            f"run {run_dir.name} has no checkpoint.pt and no shipped model at {model}: "
            "retrain it ('benchmark run ... --overwrite') or pass --model DIR"
        )
    from baselines.models import load_agent as load_model

    return functools.partial(load_model, str(model), seed=cfg.seed, **decoding(cfg))


def choose(
    episodes: pd.DataFrame, split: str, kinds: tuple[str, ...], count: int, control: str = ""
) -> pd.DataFrame:
    """The first ``count`` recorded episodes of each kind on ``split`` ('dataset/split'),
    in the record's order."""
    dataset, _, name = split.partition("/")
    part = episodes[
        (episodes["dataset"] == dataset)
        & (episodes["split"] == name)
        & (episodes["control"].fillna("") == control)
    ]
    if part.empty:
        pairs = zip(episodes["dataset"], episodes["split"], strict=True)
        have = sorted({f"{d}/{s}" for d, s in pairs})
        raise UsageError(
            f"--split {split}: the run has no episodes there; it has {', '.join(have)}"
        )
    picked = []
    for kind in kinds:
        want = part["success"] >= 0.5 if kind == "success" else part["success"] < 0.5
        picked.append(part[want].head(count).assign(kind=kind))
    return pd.concat(picked, ignore_index=True)


def top_down(walls: np.ndarray, poses: list, goal: tuple[float, float], size: int) -> np.ndarray:
    """A (size, size, 3) map: walls white on grey, the path yellow, start blue, goal green,
    the agent red with a heading tick. x grows right, z down."""
    import cv2

    points = np.concatenate([walls.reshape(-1, 2), np.array([p[:2] for p in poses]), [goal]])
    lo, hi = points.min(0) - 0.3, points.max(0) + 0.3
    scale = (size - 1) / max(float((hi - lo).max()), 1e-6)

    def px(xz) -> tuple[int, int]:
        x, z = (np.asarray(xz, dtype=float) - lo) * scale
        return round(float(x)), round(float(z))

    img = np.full((size, size, 3), 60, np.uint8)
    for a, b in walls:
        cv2.line(img, px(a), px(b), (235, 235, 235), 2)
    path = [px(p[:2]) for p in poses]
    for a, b in itertools.pairwise(path):
        cv2.line(img, a, b, (240, 200, 40), 2)
    cv2.circle(img, px(goal), 5, (40, 200, 60), -1)
    cv2.circle(img, path[0], 4, (60, 120, 255), -1)
    x, z, yaw = poses[-1]
    cv2.circle(img, path[-1], 4, (230, 50, 50), -1)
    tip = px((x + 0.35 * np.cos(yaw), z - 0.35 * np.sin(yaw)))
    cv2.line(img, path[-1], tip, (230, 50, 50), 2)
    return img


def _panel(image: np.ndarray) -> np.ndarray:
    import cv2

    views = image if image.ndim == 4 else image[None]  # panoramic: views side by side
    row = np.concatenate(list(views), axis=1)
    width = round(row.shape[1] * PANEL / row.shape[0])
    return cv2.resize(row, (width, PANEL), interpolation=cv2.INTER_NEAREST)


def compose(obs: dict, caption: str, map_img: np.ndarray | None = None) -> np.ndarray:
    """One video frame: observation | goal [| map], a caption strip below; even sizes."""
    import cv2

    panels = [_panel(np.asarray(obs["rgb"])), _panel(np.asarray(obs["imagegoal"]))]
    if map_img is not None:
        panels.append(map_img)
    body = np.concatenate(panels, axis=1)
    strip = np.full((CAPTION, body.shape[1], 3), 20, np.uint8)
    cv2.putText(strip, caption, (6, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
    frame = np.concatenate([body, strip], axis=0)
    h, w = frame.shape[:2]
    return np.ascontiguousarray(frame[: h - h % 2, : w - w % 2])


def write_mp4(frames: list[np.ndarray], path: Path, fps: int = FPS) -> None:
    """H.264 (yuv420p) MP4, written beside ``path`` and renamed into place."""
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with av.open(str(tmp), mode="w", format="mp4") as container:
        stream = container.add_stream("libx264", rate=fps)
        stream.height, stream.width = frames[0].shape[:2]
        stream.pix_fmt = "yuv420p"
        for image in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    os.replace(tmp, path)


def _action_name(task: str, action) -> str:
    if action is None:
        return ""
    if task.endswith("imagenav"):
        from tasks.nav_actions import NAMES

        return NAMES[int(action)]
    return f"decision {int(action)}"


def make(
    run_dir: Path,
    cfg: config_mod.RunConfig,
    episodes: pd.DataFrame,
    out: Path,
    make_agent,
    *,
    progress: bool = True,
) -> list[Clip]:
    """Replay ``episodes`` (rows of the run's record, with a ``kind`` column) into ``out``."""
    from benchmark import evaluation

    task = TASKS.get(cfg.task)
    TASKS.load(task.name)
    clips, bar = [], Progress(len(episodes), "videos", enabled=progress, unit="clip")
    length = next(c for c in LENGTHS if c in episodes.columns)
    agent = make_agent()
    for (dataset, split), group in episodes.groupby(["dataset", "split"], sort=False):
        plan = evaluation.episode_plan(cfg, task, dataset, split)
        where = {ep["episode_id"]: i for i, ep in enumerate(plan)}
        goals = None
        if (group["control"].fillna("") != "").any():
            ref = evaluation.TaskRef(task.name, task.entry_point, dict(task.kwargs))
            goals = evaluation.shuffled_goals(cfg, ref, dataset, split, plan)
        env = evaluation.make_eval_env(cfg, task, dataset, split, plan)
        try:
            for row in group.itertuples(index=False):
                index = where[row.episode_id]
                seed = int(row.seed)  # the record's per-episode seed (benchmark.evaluation)
                control = row.control or ""
                goal = goals[index] if control and goals is not None else None
                frames, info = _replay(env, agent, index, seed, plan[index], goal, row, task.name)
                name = f"{dataset}-{split}-{row.episode_id}-{row.kind}" + (
                    f"-{control}" if control else ""
                )
                write_mp4(frames, out / f"{name}.mp4", FPS if length == "num_steps" else 2)
                clips.append(
                    Clip(
                        f"{name}.mp4", dataset, split, str(row.episode_id), control, row.kind,
                        float(row.success), int(getattr(row, length)),
                        float(info.get("success", 0.0)), int(info.get(length, len(frames) - 1)),
                    )
                )  # fmt: skip
                bar.update(len(clips))
        finally:
            env.close()
    bar.close()
    index = {
        "run": run_dir.name,
        "command": "python -m benchmark " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        **runs.git_commit(),  # the code that replayed them: commit, and whether the tree was dirty
        "clips": [{**asdict(c), "same_outcome": c.same_outcome} for c in clips],
    }
    atomic_write_bytes(out / "index.json", json.dumps(index, indent=1).encode())
    return clips


def _replay(env, agent, index, seed, episode, goal, row, task_name):
    from benchmark import evaluation

    base = env.unwrapped
    navigation = hasattr(base, "agent_pose")
    walls = scene_walls(str(row.scene_id)) if navigation else None
    observed: list[tuple[dict, Any]] = []
    poses: list[tuple[float, float, float]] = []

    def observe(obs, action, info) -> None:
        observed.append(({k: np.array(v) for k, v in obs.items()}, action))
        if navigation:
            poses.append(base.agent_pose())

    info = evaluation.run_episode(
        env, agent, index, seed, episode.get("reset"), goal, observe=observe
    )
    goal_xy = base.goal_pose()[:2] if navigation else None
    frames = []
    for t, (obs, action) in enumerate(observed):
        caption = f"step {t}  {_action_name(task_name, action)}"
        if action is None:
            caption += "  SUCCESS" if info.get("success", 0) >= 0.5 else "  failure"
        map_img = top_down(walls, poses[: t + 1], goal_xy, PANEL) if navigation else None
        frames.append(compose(obs, caption, map_img))
    return frames, info
