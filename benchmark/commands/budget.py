"""``benchmark budget``: success against training budget for runs of one imitation recipe at
several budgets, with the fitted gain per doubling of labelled frames and the budget it
extrapolates to for a target SR (``benchmark/diagnostics/budget.py``); written to ``OUT`` (default
``results/budget/``).

Example (the mini EF recipe at 0.25x-2x its data, each a results root of its own)::

    python -m benchmark budget --run results/runs/imagenav__ef__dagger__mini__seed0 \\
        --run results/experiments/budget-0.5x/runs/imagenav__ef__dagger__mini__seed0 \\
        --target rooms/val=40 --target houses/val=25 \\
        --blind results/runs/imagenav__blind__none__mini__seed0
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from pathlib import Path

from benchmark.core.errors import UsageError

NAME = "budget"
HELP = "success against labelled frames for runs of one recipe; slope and extrapolated budget"


def _target(text: str) -> tuple[str, float]:
    split, sep, value = text.partition("=")
    try:
        sr = float(value)
    except ValueError:
        sr = math.nan
    if not sep or not split or not 0 < sr <= 100:
        raise argparse.ArgumentTypeError(
            f"'{text}': expected SPLIT=SR, e.g. rooms/val=40 (SR in %, 0 < SR <= 100)"
        )
    return split, sr


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--run",
        action="append",
        required=True,
        type=Path,
        help="a run record's folder; repeatable (two budgets or more)",
    )
    parser.add_argument(
        "--target",
        action="append",
        type=_target,
        default=[],
        help="SPLIT=SR: the SR (%%) to extrapolate to, e.g. rooms/val=40",
    )
    parser.add_argument(
        "--blind", type=Path, default=None, help="the blind agent's run record, drawn as a line"
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default: the results root's budget/)"
    )


def main(args: argparse.Namespace) -> int:
    from benchmark.core.runs import atomic_write_bytes, results_root
    from benchmark.diagnostics import budget

    for path in [*args.run, *([args.blind] if args.blind else [])]:
        if not path.is_dir():
            raise UsageError(f"--run/--blind {path}: no such run folder")
    targets = dict(args.target)
    points, fits = budget.report(args.run, targets)
    if unknown := sorted(set(targets) - set(fits["split"])):
        raise UsageError(
            f"--target {unknown[0]}: not a split of these runs; they have "
            f"{', '.join(fits['split'])}"
        )
    blind = {}
    if args.blind:
        ep = budget.record_episodes(args.blind)
        blind = {
            f"{ds}/{sp}": 100 * g["success"].mean()
            for (ds, sp), g in ep.groupby(["dataset", "split"])
        }
    out = args.out or results_root() / "budget"
    command = "python -m benchmark " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    atomic_write_bytes(out / "points.csv", points.to_csv(index=False).encode())
    atomic_write_bytes(out / "fits.csv", fits.to_csv(index=False).encode())
    png = budget.figure(
        points, fits, out / "budget.png", blind, "SR against labelled frames (ours)"
    )
    md = (
        f"# Success against training budget (ours)\n\n`{command}`\n\nSR in % with 95% "
        "bootstrap CIs over episodes; fit SR = a + b log2(frames) over the runs, b's 95% "
        "interval from resampling the seeds within each budget, then each run's episodes "
        "(with one seed per budget: evaluation noise only); `frames_at_target` is the "
        "fit's forecast, not a measurement (none where b's interval reaches 0). See "
        "benchmark/diagnostics/budget.py.\n\n## Runs\n\n"
        + points.round(1).to_markdown(index=False)
        + "\n\n## Fits\n\n"
        + fits.round(2).to_markdown(index=False)
        + "\n"
    )
    atomic_write_bytes(out / "budget.md", md.encode())
    print(md)
    print(f"wrote {out / 'budget.md'}, points.csv, fits.csv and {png.name}")
    return 0
