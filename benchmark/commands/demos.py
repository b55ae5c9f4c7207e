"""``benchmark demos``: record oracle demonstrations of a task as a LeRobotDataset."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from benchmark.core import graphics
from benchmark.core.argtypes import at_least, new_dir
from benchmark.core.errors import UsageError
from benchmark.core.registry import TASKS
from benchmark.validation import resolve_config

NAME = "demos"
HELP = "record oracle demonstrations of a task's training split as a LeRobotDataset (v3.0)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True)
    parser.add_argument("--episodes", type=at_least(1), required=True)
    parser.add_argument("--profile", default="paper", help="resolution/step cap come from it")
    parser.add_argument("--seed", type=at_least(0), default=0)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument(
        "--out", type=new_dir, default=None, help="dataset directory (default: data/imitation)"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    parser.add_argument("--no-progress", action="store_true")


def main(args: argparse.Namespace) -> int:
    # The same checks and resolution as `benchmark run`, for the oracle (the demonstrator).
    spec = argparse.Namespace(
        task=args.task,
        agent="oracle",
        trainer=None,
        profile=args.profile,
        seed=args.seed,
        overrides=[*args.overrides, f"il.demos={args.episodes}"],
    )
    cfg = resolve_config(spec)
    task = TASKS.get(cfg.task)
    from baselines.trainers.common import data_root, demo_key

    out = Path(args.out) if args.out else data_root() / "demos" / demo_key(cfg)
    if (out / "complete.json").exists() and not args.overwrite:
        raise UsageError(f"dataset {out} exists; pass --overwrite to replace it")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file, not a dataset directory")
    graphics.require(task.renderer)
    from baselines.trainers.common import recorded

    start = time.perf_counter()
    data = recorded(
        cfg,
        out,
        args.episodes,
        "demos",
        noise=cfg.il.demo_noise,
        progress=not args.no_progress,
        redo=args.overwrite,
    )
    stats = json.loads((out / "complete.json").read_text())
    print(
        f"wrote {stats['episodes']} episodes / {stats['frames']} frames to {out} in "
        f"{time.perf_counter() - start:.1f} s ({stats['frames_per_s']:.1f} frames/s, oracle SR "
        f"{stats['success_rate']:.2f}); read back {len(data.action)} frames"
    )
    return 0
