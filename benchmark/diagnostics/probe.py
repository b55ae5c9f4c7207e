"""The goal-prompting probe: a static, supervised test of a fusion block in minutes.

Does a fusion block see *where the goal is* from one (observation, goal image) pair? No RL,
no closed loop: pairs are rendered on a dataset's training scenes (an episode's goal view,
and an observation from a random navigable pose within ``MAX_DISTANCE`` m of the goal,
random heading), the agent's fusion block plus a small head is trained to predict

* ``bearing``: the goal position's direction relative to the observer's heading, 8 bins of
  45 degrees (bin 0 straight ahead, counter-clockwise);
* ``distance``: the geodesic distance bin, [0, 1), [1, 2), [2, 3), [3, 4] m;
* ``stop``: whether STOP here would succeed (geodesic < 1 m, habitat's success radius);

and scored on the val scenes by balanced accuracy (the mean of the classes' recalls:
answering one label always scores 1/K however unbalanced the labels are, so "beats
chance" means the same for every head), with a 95% interval from a bootstrap over the val
goals (each goal's views stay together: they share the goal image). Raw accuracy beside
the label prior (always answering the training split's most common label) is kept too.
The pairs are rendered once per (dataset, count, resolution, seed) and cached, so every
variant sees the same data and two variants are compared pair by pair
(``benchmark/diagnostics/probe_report.py``).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from benchmark.core.progress import Progress
from benchmark.core.registry import resolve_agent
from benchmark.core.seeding import rng, stable_seed
from benchmark.report.stats import balanced_accuracy, grouped_bootstrap
from tasks.houses import data_dir

HEADS = {"bearing": 8, "distance": 4, "stop": 2}
MAX_DISTANCE = 4.0
VIEWS_PER_GOAL = 4
#: The seeded stream of the probe's bootstrap intervals.
BOOTSTRAP_STREAM = "probe-bootstrap"


def _labels(obs_xz, yaw: float, goal_xz, geodesic: float) -> tuple[int, int, int]:
    dx, dz = goal_xz[0] - obs_xz[0], goal_xz[1] - obs_xz[1]
    # MiniWorld's heading: a step at yaw h moves by (cos h, -sin h) in (x, z).
    rel = math.atan2(math.sin(math.atan2(-dz, dx) - yaw), math.cos(math.atan2(-dz, dx) - yaw))
    bearing = math.floor((rel + math.pi / 8) / (math.pi / 4)) % 8
    return bearing, min(int(geodesic), 3), int(geodesic < 1.0)


def goal_groups(n: int) -> np.ndarray:
    """The goal each of ``n`` rendered pairs belongs to (:func:`render_pairs` renders
    ``VIEWS_PER_GOAL`` views of each goal in a row)."""
    return np.arange(n) // VIEWS_PER_GOAL


def render_pairs(
    dataset: str, split: str, n: int, resolution: int, seed: int, progress: bool = True
) -> dict[str, np.ndarray]:
    """``n`` (observation, goal, labels) pairs from ``dataset``/``split`` episodes."""
    from tasks import episodes as E
    from tasks.imagenav import ImageNavEnv

    goals = -(-n // VIEWS_PER_GOAL)
    if split == "train":
        eps = E.train_episodes(dataset, 30, progress=progress)
    else:
        eps = E.eval_episodes(dataset, split, max(1, goals // 2), progress=progress)
    g = rng("probe-pairs", seed, dataset, split, n)
    picks = sorted(
        g.choice(len(eps), size=goals, replace=len(eps) < goals).tolist(),
        key=lambda i: (eps[i]["scene_id"], i),
    )
    env = ImageNavEnv(dataset=dataset, split=split, resolution=resolution, episodes=eps)
    out = {k: [] for k in ("rgb", "goal", *HEADS)}
    bar = Progress(n, f"probe pairs {dataset}/{split}", enabled=progress, unit="pair")
    try:
        for i in picks:
            obs, _ = env.reset(seed=stable_seed("probe", seed, i), options={"episode_index": i})
            gx, gz, _ = env.goal_pose()
            pts = env._grid.navigable_points()
            d = np.array([env.geodesic_distance(p) for p in pts[:: max(1, len(pts) // 400)]])
            near = pts[:: max(1, len(pts) // 400)][d <= MAX_DISTANCE]
            for _ in range(VIEWS_PER_GOAL):
                if len(out["rgb"]) >= n:
                    break
                x, z = near[int(g.integers(len(near)))] + g.uniform(-0.05, 0.05, 2)
                if not env.is_free((x, z)):
                    x, z = near[int(g.integers(len(near)))]
                yaw = float(g.uniform(-math.pi, math.pi))
                labels = _labels((x, z), yaw, (gx, gz), env.geodesic_distance((x, z)))
                out["rgb"].append(env._world.render_view((x, z), yaw))
                out["goal"].append(obs["imagegoal"])
                for key, value in zip(HEADS, labels, strict=True):
                    out[key].append(value)
                bar.update(len(out["rgb"]))
    finally:
        bar.close()
        env.close()
    return {
        k: np.asarray(v, dtype=np.uint8 if k in ("rgb", "goal") else np.int64)
        for k, v in out.items()
    }


def cached_pairs(
    dataset: str, split: str, n: int, resolution: int, seed: int, progress: bool = True
) -> dict[str, np.ndarray]:

    path = Path(data_dir()) / "probe" / f"{dataset}-{split}-{n}-{resolution}px-seed{seed}.npz"
    if path.exists():
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    pairs = render_pairs(dataset, split, n, resolution, seed, progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **pairs)
    tmp.replace(path)
    return pairs


class ProbeNet(nn.Module):
    """The agent's fusion block, then Linear(128) + ReLU and one linear head per label."""

    def __init__(self, fusion: nn.Module):
        super().__init__()
        self.fusion = fusion
        self.hidden = nn.Sequential(nn.Linear(fusion.out_features, 128), nn.ReLU())
        self.heads = nn.ModuleDict({k: nn.Linear(128, n) for k, n in HEADS.items()})

    def forward(self, rgb: torch.Tensor, goal: torch.Tensor) -> dict[str, torch.Tensor]:
        views = rgb.reshape(-1, self.fusion.num_views, *rgb.shape[-3:])
        x = self.hidden(self.fusion(views, self.fusion.encode_goal(goal)))
        return {k: head(x) for k, head in self.heads.items()}


def probe(
    agent: str,
    train: dict,
    val: dict,
    *,
    epochs: int,
    seed: int,
    lr: float = 1e-3,
    batch: int = 64,
    progress: bool = True,
) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Train the probe of ``agent`` (``name[:variant]``) on ``train``; score it on ``val``:
    its row (accuracies, balanced accuracies with their intervals) and its predictions on
    the val pairs, per head."""
    import gymnasium

    from baselines.agents import build, nav_observation_space

    spec, variant = resolve_agent(agent)
    torch.manual_seed(stable_seed("probe-init", seed, agent))
    res = int(train["rgb"].shape[1])
    policy = build(
        spec.name, variant, nav_observation_space(res), gymnasium.spaces.Discrete(4), device="cpu"
    )
    net = ProbeNet(policy.fusion)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    tensors = {k: torch.as_tensor(v) for k, v in train.items()}
    gen = torch.Generator().manual_seed(stable_seed("probe-order", seed, agent))
    n, started = len(tensors["rgb"]), time.perf_counter()
    bar = Progress(epochs, f"probe {agent}", enabled=progress, unit="epoch")
    for epoch in range(epochs):
        net.train()
        for idx in torch.randperm(n, generator=gen).split(batch):
            out = net(tensors["rgb"][idx], tensors["goal"][idx])
            loss = sum(F.cross_entropy(out[k], tensors[k][idx]) for k in HEADS)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        bar.update(epoch + 1, loss=float(loss.detach()))
    bar.close()
    net.eval()
    vt = {k: torch.as_tensor(v) for k, v in val.items()}
    with torch.no_grad():
        preds = {k: [] for k in HEADS}
        for idx in torch.arange(len(vt["rgb"])).split(256):
            out = net(vt["rgb"][idx], vt["goal"][idx])
            for k in HEADS:
                preds[k].append(out[k].argmax(-1))
    row: dict[str, float] = {"agent": agent, "train_pairs": n, "val_pairs": len(vt["rgb"])}
    predicted = {k: torch.cat(preds[k]).numpy() for k in HEADS}
    groups = goal_groups(len(vt["rgb"]))
    for k, classes in HEADS.items():
        pred, label = predicted[k], val[k]
        majority = int(np.bincount(train[k], minlength=classes).argmax())
        row[f"{k}_acc"] = float((pred == label).mean())
        row[f"{k}_prior"] = float((label == majority).mean())
        bacc, lo, hi = grouped_bootstrap(
            lambda i, p=pred, y=label: balanced_accuracy(p[i], y[i]),
            groups,
            seed=seed,
            stream=BOOTSTRAP_STREAM,
        )
        row.update({f"{k}_bacc": bacc, f"{k}_lo": lo, f"{k}_hi": hi})
        row[f"{k}_chance"] = 1.0 / len(np.unique(label))
    row["seconds"] = round(time.perf_counter() - started, 1)
    return row, predicted
