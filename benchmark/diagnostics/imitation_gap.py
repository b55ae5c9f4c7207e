"""The imitation gap: where the geodesic oracle acts on what a memoryless learner cannot see.

The mini navigation agents imitate a shortest-path oracle that turns toward the way round
a wall or through a door even when neither the goal nor that way is in view. A policy that
sees only the current view and the goal image then meets the same image before a LEFT and
before a RIGHT (Weihs et al., NeurIPS 2021, "Bridging the Imitation Gap by Adaptive
Insubordination"). This module measures that gap with privileged geometry, for analysis
only (no agent sees it):

- :func:`goal_visibility`: whether the goal point is inside the camera's field of view and
  in line of sight (no wall segment between; furniture ignored);
- :func:`sample_frames`: oracle-labelled frames of the mini demonstration recipe (DART
  noise on training episodes, as ``baselines/trainers/recorders.py`` records them), each
  with its visibility and its episode's shape (straight: geodesic within 10% of the
  straight line, else a detour), and, given a shipped model, the model's prediction;
- :func:`episode_geometry` and :func:`sr_by_group`: the success of recorded evaluation
  episodes split the same ways, over seeds, with hierarchical bootstrap intervals.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from baselines.reference import OracleAgent
from benchmark.core.registry import TASKS, load_builtins
from benchmark.core.seeding import rng, stable_seed
from benchmark.diagnostics.speed_rates import mini_config
from benchmark.report import stats
from tasks.episodes import scene_walls

#: An episode is *straight* when its geodesic distance is within this factor of the
#: straight line (habitat's ``geodesic/euclidean < 1.1`` rule), else a *detour*.
STRAIGHT_RATIO = 1.1
#: The camera's horizontal field of view (``tasks/world.py`` HFOV), degrees.
HFOV = 90.0
ACTIONS = ("STOP", "FORWARD", "LEFT", "RIGHT")


def goal_visibility(
    segs: np.ndarray, pose: Sequence[float], goal: Sequence[float], hfov: float = HFOV
) -> tuple[bool, bool]:
    """(in field of view, in line of sight) of the point ``goal`` (x, z) from ``pose``
    (x, z, MiniWorld heading: direction ``(cos h, -sin h)``), against the wall segments
    ``segs`` (``tasks.geometry.wall_segments``).

    >>> walls = np.array([[[1.0, -1.0], [1.0, 1.0]]])  # a wall at x = 1
    >>> goal_visibility(walls, (0.0, 0.0, 0.0), (0.5, 0.0))  # ahead, before the wall
    (True, True)
    >>> goal_visibility(walls, (0.0, 0.0, 0.0), (2.0, 0.0))  # ahead, behind the wall
    (True, False)
    >>> goal_visibility(walls, (0.0, 0.0, math.pi), (0.5, 0.0))  # behind the agent
    (False, True)
    """
    from tasks.geometry import ray_wall_distance

    x, z, yaw = pose
    dx, dz = goal[0] - x, goal[1] - z
    bearing = math.atan2(-dz, dx)
    off = math.atan2(math.sin(bearing - yaw), math.cos(bearing - yaw))
    in_fov = abs(off) <= math.radians(hfov) / 2
    clear = ray_wall_distance(segs, (x, z), bearing) > math.hypot(dx, dz)
    return bool(in_fov), bool(clear)


def _shape(geodesic: float, start: Sequence[float], goal: Sequence[float]) -> str:
    euclid = math.hypot(goal[0] - start[0], goal[1] - start[1])
    return "straight" if geodesic <= STRAIGHT_RATIO * max(euclid, 1e-6) else "detour"


def sample_frames(
    episodes: int, noise: float | None = None, model: Path | None = None, seed: int = 0
) -> pd.DataFrame:
    """One row per oracle-labelled frame of ``episodes`` training episodes of the mini
    recipe (``il.demo_noise`` unless ``noise``): the oracle's label, the executed action,
    the goal's visibility, the episode's shape, and (with ``model``, a shipped model
    folder) the model's greedy prediction of the frame."""
    from baselines.trainers.envs import make_env

    load_builtins()
    cfg = mini_config()
    noise = cfg.il.demo_noise if noise is None else noise
    env = make_env(TASKS.get(cfg.task), cfg)
    predict = _predictor(model) if model is not None else None
    rows, batch = [], []
    try:
        planner = env.unwrapped
        for ep in range(episodes):
            ep_seed = stable_seed("imitation-gap", seed, ep)
            index = planner.draw_episode_index(ep_seed)
            obs, info = env.reset(seed=ep_seed, options={"episode_index": index})
            oracle, mix = OracleAgent(), rng("imitation-gap-mix", seed, ep)
            oracle.reset(planner, ep_seed)
            episode = planner.episode
            segs = scene_walls(episode["scene_id"])
            goal = planner.goal_pose()[:2]
            start = planner.agent_pose()[:2]
            shape = _shape(episode["info"]["geodesic_distance"], start, goal)
            for step in itertools.count():
                label = oracle.act(obs, info)
                act = label
                if noise > 0 and mix.random() < noise:
                    act = int(planner.dart_action(mix))
                in_fov, clear = goal_visibility(segs, planner.agent_pose(), goal)
                rows.append(
                    dict(
                        episode=ep,
                        step=step,
                        label=ACTIONS[label],
                        executed=ACTIONS[act],
                        in_fov=in_fov,
                        line_of_sight=clear,
                        visible=in_fov and clear,
                        shape=shape,
                    )
                )
                if predict is not None:
                    batch.append({k: np.array(v) for k, v in obs.items()})
                obs, _, term, trunc, info = env.step(act)
                if term or trunc:
                    break
    finally:
        env.close()
    frame = pd.DataFrame(rows)
    if predict is not None:
        frame["predicted"] = [ACTIONS[a] for a in predict(batch)]
    return frame


def _predictor(model: Path):
    """The argmax of a shipped model's logits (``baselines/models.py``) on a list of frames:
    what its teacher-forced accuracy counts (the training curve's ``val_acc``)."""
    import torch

    from baselines.models import load_policy

    policy, _ = load_policy(model, device="cpu")

    @torch.no_grad()
    def predict(frames: list[dict]) -> list[int]:
        out = []
        for i in range(0, len(frames), 256):
            part = frames[i : i + 256]
            obs = {k: torch.as_tensor(np.stack([f[k] for f in part])) for k in part[0]}
            n = len(part)
            res = policy(
                obs,
                policy.initial_hidden(n),
                torch.zeros(n, dtype=torch.long),
                torch.zeros(n),
                None,
            )
            out += res.logits.argmax(-1).tolist()
        return out

    return predict


def frame_summary(frames: pd.DataFrame) -> pd.DataFrame:
    """Per (visible, shape) group: share of frames, the oracle's label mix, and (with
    predictions) the model's accuracy and how often it turns the other way than the
    oracle (LEFT for RIGHT or RIGHT for LEFT, among the oracle's turns)."""
    groups = []
    for keys, g in frames.groupby(["visible", "shape"], sort=True):
        row = dict(
            goal_in_view=bool(keys[0]), shape=keys[1], frames=len(g), share=len(g) / len(frames)
        )
        for a in ACTIONS:
            row[f"label_{a.lower()}"] = float((g["label"] == a).mean())
        if "predicted" in g:
            row["accuracy"] = float((g["predicted"] == g["label"]).mean())
            turns = g[g["label"].isin(["LEFT", "RIGHT"])]
            other = {"LEFT": "RIGHT", "RIGHT": "LEFT"}
            row["turn_flipped"] = (
                float((turns["predicted"] == turns["label"].map(other)).mean())
                if len(turns)
                else math.nan
            )
        groups.append(row)
    return pd.DataFrame(groups)


def episode_geometry(dataset: str, split: str, per_difficulty: int, difficulties) -> pd.DataFrame:
    """Per evaluation episode of a split: its shape and whether the goal is in view at the
    start (keyed by scene and episode id, as the records' rows are)."""
    from tasks import episodes as E

    rows = []
    for ep in E.eval_episodes(dataset, split, per_difficulty, difficulties):
        start = (ep["start_position"][0], ep["start_position"][2])
        goal = (ep["goals"][0]["position"][0], ep["goals"][0]["position"][2])
        yaw = E.quaternion_yaw(ep["start_rotation"])
        segs = scene_walls(ep["scene_id"])
        in_fov, clear = goal_visibility(segs, (*start, yaw), goal)
        rows.append(
            dict(
                scene_id=ep["scene_id"],
                episode_id=str(ep["episode_id"]),
                shape=_shape(ep["info"]["geodesic_distance"], start, goal),
                goal_in_view=in_fov and clear,
            )
        )
    return pd.DataFrame(rows)


def sr_by_group(records: dict[str, list[Path]], geometry: pd.DataFrame, split: str):
    """SR [95% hierarchical CI] of each agent's runs (label -> run directories) on
    ``split`` ('dataset/split'), per episode shape and per goal-in-view at the start."""
    out = []
    for label, paths in records.items():
        eps = []
        for p in paths:
            df = pd.read_parquet(p / "episodes.parquet")
            df = df[(df["dataset"] + "/" + df["split"] == split) & (df["control"].fillna("") == "")]
            df = df.assign(episode_id=df["episode_id"].astype(str), run=p.name)
            eps.append(df.merge(geometry, on=["scene_id", "episode_id"], how="inner"))
        data = pd.concat(eps)
        for column in ("shape", "goal_in_view"):
            for value, g in data.groupby(column, sort=True):
                matrix = g.pivot_table(
                    index="run", columns=["scene_id", "episode_id"], values="success"
                )
                mean, lo, hi = stats.hierarchical_ci(matrix.to_numpy(), shared=True)
                out.append(
                    dict(
                        agent=label,
                        split=split,
                        group=f"{column}={value}",
                        seeds=len(paths),
                        episodes=matrix.shape[1],
                        sr=100 * mean,
                        lo=100 * lo,
                        hi=100 * hi,
                    )
                )
    return pd.DataFrame(out)


def figure(sr: pd.DataFrame, out: Path) -> None:
    """SR per episode group, one bar (with its CI) per agent and group."""
    from benchmark.report.curves import _pyplot

    plt = _pyplot()
    groups = sorted(sr["group"].unique())
    agents = list(dict.fromkeys(sr["agent"]))
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(groups), 3.4))
    width = 0.8 / max(len(agents), 1)
    for k, agent in enumerate(agents):
        part = sr[sr["agent"] == agent].set_index("group").reindex(groups)
        xs = np.arange(len(groups)) + (k - (len(agents) - 1) / 2) * width
        err = np.vstack([part["sr"] - part["lo"], part["hi"] - part["sr"]])
        ax.bar(xs, part["sr"], width, yerr=err, capsize=2, label=agent)
    ax.set_xticks(np.arange(len(groups)), [g.replace("=", "\n") for g in groups], fontsize=8)
    ax.set_ylabel("SR % (95% CI)")
    ax.set_title("Success by episode shape and goal visibility at the start", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
