"""``benchmark soak``: long random-action runs of every task with invariants checked at
every step (free space, metric ranges) and the process's memory reported
(benchmark/diagnostics/soak.py).

``python -m benchmark soak`` runs the whole matrix (each navigation task and dataset,
rearrange) and writes ``results/soak/soak.md`` and ``soak.csv``; ``--task``/``--dataset``
pick one row. The exit code is 1 if any invariant was violated.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from benchmark.core.argtypes import at_least, resolution
from benchmark.core.errors import UnknownNameError

NAME = "soak"
HELP = "random-action soak of each task: steps/s, memory growth, free-space and metric checks"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", default=None, help="one task (default: the whole matrix)")
    parser.add_argument("--dataset", default=None, help="one dataset of the matrix")
    parser.add_argument(
        "--steps",
        type=at_least(1),
        default=100_000,
        help="steps per navigation row (default 100000)",
    )
    parser.add_argument(
        "--decisions",
        type=at_least(1),
        default=2_000,
        help="decisions for rearrange (default 2000: ~14 decisions/s)",
    )
    parser.add_argument("--resolution", type=resolution, default=64)
    parser.add_argument("--no-progress", action="store_true")


def main(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmark.core.runs import atomic_write_bytes, results_root
    from benchmark.diagnostics.soak import MATRIX, soak

    rows = [r for r in MATRIX if (args.task in (None, r[0])) and (args.dataset in (None, r[1]))]
    if not rows:
        valid = sorted({f"{t}/{d}" for t, d, _ in MATRIX})
        raise UnknownNameError("soak row", f"{args.task or '*'}/{args.dataset or '*'}", valid)
    results = []
    for task, dataset, split in rows:
        steps = args.decisions if task == "rearrange" else args.steps
        res = soak(
            task, dataset, split, steps, resolution=args.resolution, progress=not args.no_progress
        )
        results.append(res.row())
        print(
            f"{task} {dataset}: {res.steps} steps, {res.episodes} episodes, {res.rate:.0f}/s, "
            f"RSS {res.rss_start_mb:.0f} -> {res.rss_end_mb:.0f} MB, "
            f"{len(res.violations)} violations",
            flush=True,
        )
        for v in res.violations[:5]:
            print(f"  {v}")
    frame = pd.DataFrame(results)
    table = frame.to_markdown(index=False)
    print(table)
    if args.task is None and args.dataset is None:  # the whole matrix: the committed report
        out = results_root() / "soak"
        command = "python -m benchmark " + shlex.join(sys.argv[1:] if sys.argv[1:] else [NAME])
        atomic_write_bytes(out / "soak.csv", frame.to_csv(index=False).encode())
        atomic_write_bytes(out / "soak.md", f"`{command}`\n\n{table}\n".encode())
        print(f"wrote {out / 'soak.md'}")
    return 1 if frame["violations"].sum() else 0
