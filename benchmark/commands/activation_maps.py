"""``benchmark activation-maps``: EigenCAM heat maps of trained EF/MF runs (a PNG).

Frames come from the first run's first evaluation split (held-out scenes): the view
halfway along the oracle's path to each of ``--episodes`` episodes, with its goal image.
Each run adds a column of heat maps of its fusion layer over the same views
(:mod:`benchmark.diagnostics.activation_maps`), so EF and MF can be compared frame by frame.
"""

from __future__ import annotations

import argparse

from benchmark.core import graphics
from benchmark.core.argtypes import at_least, new_file
from benchmark.core.errors import UsageError
from benchmark.core.registry import TASKS, load_builtins, resolve_agent
from benchmark.eval_records import source_run, stored_config

NAME = "activation-maps"
HELP = "EigenCAM heat maps of trained EF/MF runs on held-out frames (results/figures/)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--run",
        dest="runs",
        action="append",
        required=True,
        help="a finished EF or MF run (directory or id); repeat to compare",
    )
    parser.add_argument("--episodes", type=at_least(1), default=6, help="frames (one per episode)")
    parser.add_argument(
        "--out",
        type=new_file,
        default=None,
        help="PNG file (default: results/figures/activation_maps_<task>.png)",
    )


def draw(frames: list[dict], columns: list[tuple[str, object]], out: str) -> str:
    """Rows = frames: goal | view | one heat-map overlay per (title, (N, H, W) maps)."""

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = 2 + len(columns)
    fig, axes = plt.subplots(
        len(frames), cols, figsize=(1.9 * cols, 1.9 * len(frames)), squeeze=False
    )
    for r, frame in enumerate(frames):
        axes[r, 0].imshow(frame["goal"])
        axes[r, 1].imshow(frame["rgb"])
        axes[r, 0].set_title(f"goal ({frame['episode_id']})", fontsize=6)
        axes[r, 1].set_title(f"view, {frame['where']}", fontsize=6)
        for c, (title, maps) in enumerate(columns):
            ax = axes[r, 2 + c]
            ax.imshow(frame["rgb"])
            ax.imshow(maps[r], cmap="jet", alpha=0.45, vmin=0.0, vmax=1.0)
            ax.set_title(title, fontsize=6)
    from benchmark.report.curves import save_image_grid

    return save_image_grid(fig, axes, out)


def main(args: argparse.Namespace) -> int:
    import numpy as np

    from baselines.policy_agent import load_agent
    from benchmark.core.runs import results_root
    from benchmark.diagnostics.activation_maps import activation_maps, fusion_layer, held_out_frames

    load_builtins()
    runs = []
    for text in args.runs:
        path = source_run(text)
        cfg = stored_config(path)
        if not resolve_agent(cfg.agent)[0].trainable or not (path / "checkpoint.pt").exists():
            raise UsageError(
                f"run {path.name} has no checkpoint.pt to draw (a trained EF or "
                "MF run of this machine is needed; checkpoints are not "
                "committed)"
            )
        policy = load_agent(str(path / "checkpoint.pt")).policy
        _, _, where = fusion_layer(policy.fusion)
        runs.append((path, cfg, policy, where))
    first = runs[0][1]
    if any(
        cfg.task != first.task or cfg.env.resolution != first.env.resolution
        for _, cfg, _, _ in runs
    ):
        raise UsageError("the runs compared must share their task and env.resolution")
    task = TASKS.get(first.task)
    graphics.require(task.renderer)
    TASKS.load(task.name)
    frames = held_out_frames(first, task, args.episodes)
    rgb = np.stack([f["rgb"] for f in frames])
    goal = np.stack([f["goal"] for f in frames])
    columns = [
        (f"{cfg.agent} ({where})", activation_maps(policy, rgb, goal))
        for _, cfg, policy, where in runs
    ]
    out = args.out or results_root() / "figures" / f"activation_maps_{first.task}.png"
    print(f"wrote {draw(frames, columns, str(out))}")
    return 0
