"""``benchmark goal-views``: how often goal images face a nearby wall, and how recorded runs
do on those goals (``benchmark/diagnostics/goal_views.py``); written to ``results/goal_views/``.

Example: ``python -m benchmark goal-views --run imagenav__ef__dagger__mini__seed0 --run
imagenav__blind__none__mini__seed0``.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from benchmark.core.errors import UsageError

NAME = "goal-views"
HELP = "share of goal images facing a nearby wall, and runs' success on them"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--run",
        action="append",
        required=True,
        help="a run id (results/runs/) or evaluation record id (results/evals/); repeatable",
    )
    parser.add_argument(
        "--near",
        type=float,
        default=1.0,
        help="near a wall: its distance below this (m, default 1.0)",
    )


def main(args: argparse.Namespace) -> int:
    from benchmark.core.runs import atomic_write_bytes, results_root
    from benchmark.diagnostics import goal_views

    if not args.near > 0:
        raise UsageError(f"--near {args.near}: must be > 0 (metres)")
    root = results_root()
    paths = []
    for rid in args.run:
        found = [p for p in (root / "runs" / rid, root / "evals" / rid) if p.is_dir()]
        if not found:
            raise UsageError(f"--run {rid}: no run or evaluation record of that id under {root}")
        paths.append(found[0])
    table = goal_views.report(paths, near=args.near)
    command = "python -m benchmark " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    out = root / "goal_views"
    atomic_write_bytes(out / "goal_views.csv", table.to_csv(index=False).encode())
    md = (
        f"# Goal images facing a wall (ours)\n\n`{command}`\n\nA goal is near a wall when "
        f"its wall distance is below {args.near:g} m (benchmark/diagnostics/goal_views.py); "
        "success "
        "rates in %.\n\n" + table.to_markdown(index=False) + "\n"
    )
    atomic_write_bytes(out / "goal_views.md", md.encode())
    print(table.to_markdown(index=False))
    print(f"wrote {out / 'goal_views.md'} and goal_views.csv")
    return 0
