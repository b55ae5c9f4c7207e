"""``benchmark videos``: MP4 clips of a recorded run's evaluation episodes
(``benchmark/report/videos.py``), written to ``results/videos/<run id>/`` with an
``index.json`` that says whether each replay reached its recorded outcome.

Example: ``python -m benchmark videos --run imagenav__ef__dagger__mini__seed0`` (the first
3 successes and 3 failures on the run's first evaluation split).
"""

from __future__ import annotations

import argparse
import shutil

from benchmark.core import graphics
from benchmark.core.argtypes import at_least
from benchmark.core.errors import UsageError
from benchmark.core.fields import CONTROLS
from benchmark.core.registry import TASKS, load_builtins
from benchmark.eval_records import source_run, stored_config

NAME = "videos"
HELP = "MP4 clips of a run's evaluation episodes (observation, goal, top-down path)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run", required=True, help="a run id (results/runs/) or run directory")
    parser.add_argument(
        "--episodes",
        default="success,failure",
        help="which recorded episodes: success, failure or both, comma-separated",
    )
    parser.add_argument("--count", type=at_least(1), default=3, help="clips per kind (default 3)")
    parser.add_argument(
        "--split", default=None, help="dataset/split (default: the run's first evaluation split)"
    )
    parser.add_argument(
        "--control", default="", help="'' (the agent) or shuffled-goal (its control episodes)"
    )
    parser.add_argument("--model", default=None, help="a model folder (default: the run's own)")
    parser.add_argument("--overwrite", action="store_true", help="replace the run's clips")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    from pathlib import Path

    import pandas as pd

    from benchmark.core.runs import results_root
    from benchmark.report import videos
    from benchmark.report.loading import read_record

    load_builtins()
    kinds = tuple(k.strip() for k in args.episodes.split(",") if k.strip())
    bad = [k for k in kinds if k not in videos.KINDS]
    if not kinds or bad:
        raise UsageError(f"--episodes {args.episodes}: valid kinds are {', '.join(videos.KINDS)}")
    if args.control and args.control not in CONTROLS:
        raise UsageError(f"--control {args.control}: valid are '' and {', '.join(CONTROLS)}")
    path = source_run(args.run)
    cfg = stored_config(path)
    _, episodes = read_record(path)
    if episodes is None or episodes.empty:
        raise UsageError(f"run {path.name} has no evaluation episodes (episodes.parquet)")
    split = args.split or f"{episodes['dataset'].iloc[0]}/{episodes['split'].iloc[0]}"
    chosen = videos.choose(episodes, split, kinds, args.count, args.control)
    model = Path(args.model) if args.model else None
    make_agent = videos.agent_factory(path, cfg, model)
    out = results_root() / "videos" / path.name
    if out.exists() and not args.overwrite:
        raise UsageError(f"{out} exists; pass --overwrite to replace its clips")
    graphics.require(TASKS.get(cfg.task).renderer)
    staging = out.with_name(f".{out.name}.partial")
    shutil.rmtree(staging, ignore_errors=True)
    clips = videos.make(path, cfg, chosen, staging, make_agent, progress=not args.no_progress)
    if out.exists():
        shutil.rmtree(out)
    staging.rename(out)
    rows = [{**c.__dict__, "same outcome": c.same_outcome} for c in clips]
    print(pd.DataFrame(rows).drop(columns=["dataset"]).to_markdown(index=False))
    same = sum(c.same_outcome for c in clips)
    print(
        f"wrote {len(clips)} clips to {out} ({same} of {len(clips)} replay their recorded outcome)"
    )
    return 0
