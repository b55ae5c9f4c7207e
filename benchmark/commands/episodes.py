"""``benchmark episodes``: generate ImageNav episode files (deterministic; json.gz).

Example: ``python -m benchmark episodes --dataset houses --split train --per-scene 9000``
writes ``<data>/episodes/.../houses/train/NNN.json.gz`` for the 72 training scenes.
"""

from __future__ import annotations

import argparse
import time

from benchmark.core.argtypes import at_least, new_dir
from benchmark.core.errors import UsageError

NAME = "episodes"
HELP = "generate ImageNav episodes for a dataset split (json.gz, habitat ImageNav fields)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", default="houses", help="houses, houses-large, houses-novel")
    parser.add_argument("--split", default="train", help="train, val or val-b")
    parser.add_argument(
        "--per-scene",
        type=at_least(3),
        default=None,
        help="episodes per scene (>= 3), a third per difficulty (default: train "
        "9000, paper; eval splits: 1000 per difficulty over the split)",
    )
    parser.add_argument("--workers", type=at_least(1), default=2, help="parallel processes")
    parser.add_argument("--scenes", type=at_least(1), default=None, help="only the first N scenes")
    parser.add_argument(
        "--root", type=new_dir, default=None, help="data directory (default $FGBENCH_DATA)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    import math

    from tasks import episodes as E
    from tasks.houses import dataset

    scene_split, _ = E.resolve_split(args.dataset, args.split)
    n_scenes = dataset(args.dataset).splits[scene_split]
    if args.per_scene is None:
        per = 3000 if scene_split == "train" else math.ceil(1000 / n_scenes)
    else:
        per = args.per_scene // 3
    scenes = range(min(n_scenes, args.scenes or n_scenes))
    if args.root:  # here, not in a worker process: a place that cannot be made is one line
        try:
            args.root.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise UsageError(
                f"--root {args.root}: cannot create it ({err.strerror or err}); "
                "name a directory that can be written"
            ) from None
    start = time.perf_counter()
    E.ensure_episodes(
        args.dataset,
        args.split,
        per,
        scenes,
        workers=args.workers,
        root=str(args.root) if args.root else None,
        progress=not args.no_progress,
    )
    wall = time.perf_counter() - start
    total = 3 * per * len(scenes)
    print(
        f"{total} episodes ({len(scenes)} scenes x {3 * per}) for {args.dataset}/{args.split} "
        f"in {wall:.1f} s ({total / max(wall, 1e-9):.0f} episodes/s, {args.workers} workers)"
    )
    return 0
