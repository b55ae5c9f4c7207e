"""``benchmark speed``: each training loop's rate beside the limit it should approach.

One table (``benchmark/diagnostics/speed.py`` says how each figure is measured and what it is
compared with), printed and written to ``results/speed/speed.csv`` (with the machine's
CPU count and torch thread count as columns) and ``speed.md``. ``--only`` measures some
figures, and the env rates they are compared with, into ``speed-<figures>.csv/.md``;
``--quick`` uses small sizes.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmark.core.argtypes import at_least
from benchmark.core.errors import UsageError
from benchmark.diagnostics import speed
from benchmark.diagnostics.speed import FIGURES

NAME = "speed"
HELP = "each training loop's rate (demos, DAgger, BC, eval, rearrange, PPO) beside its limit"
COLUMNS = ("name", "rate", "unit", "limit", "limit_of", "ratio", "overhead_s", "note")


def add_arguments(parser: argparse.ArgumentParser) -> None:

    parser.add_argument("--quick", action="store_true", help="small sizes, for a first look")
    parser.add_argument(
        "--only",
        nargs="+",
        metavar="NAME",
        default=None,
        help=f"only these figures: {', '.join(FIGURES)} (default: all)",
    )
    parser.add_argument(
        "--threads",
        type=at_least(0),
        default=0,
        metavar="N",
        help="torch threads of this process while measuring (default: torch's own; 1 gives "
        "steadier figures on a busy machine)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def frame(rows: Sequence[Any]):
    """The rows as a DataFrame with :data:`COLUMNS` (NaN where there is no limit)."""
    import pandas as pd

    def num(x: float | None) -> float:
        return float("nan") if x is None else x

    return pd.DataFrame(
        [
            (
                r.name,
                r.rate,
                r.unit,
                num(r.limit),
                r.limit_of,
                num(r.ratio),
                num(r.overhead_s),
                r.note,
            )
            for r in rows
        ],
        columns=list(COLUMNS),
    )


def table(rows: Sequence[Any]) -> str:
    """A markdown table: rates to 3 significant digits, ratios to 2 places."""
    data = frame(rows).astype(object)
    for col, fmt in (("rate", ".3g"), ("limit", ".3g"), ("ratio", ".2f"), ("overhead_s", ".1f")):
        data[col] = ["" if x != x else format(x, fmt) for x in data[col]]  # NaN -> blank
    return data.to_markdown(index=False, disable_numparse=True)


def machine(threads: int = 0) -> dict[str, int]:
    """CPUs and the torch threads measured with (``--threads``, else torch's own count;
    recorders and eval workers use 1 each)."""
    import torch

    return {"cpus": os.cpu_count() or 0, "torch_threads": threads or torch.get_num_threads()}


def write(
    rows: Sequence[Any],
    out_dir: Path,
    *,
    sizes: str,
    command: str,
    threads: int = 0,
    stem: str = "speed",
) -> list[Path]:
    """``<stem>.csv`` (the rows plus machine columns) and ``<stem>.md`` under ``out_dir``."""
    from benchmark.core.runs import atomic_write_bytes, git_commit

    info, commit = machine(threads), git_commit()
    csv, md = out_dir / f"{stem}.csv", out_dir / f"{stem}.md"
    data = frame(rows).assign(**info, sizes=sizes)
    atomic_write_bytes(csv, data.to_csv(index=False).encode())
    when = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    version = (commit["commit"] or "unknown")[:10] + (" (dirty)" if commit["dirty"] else "")
    lines = [
        "# Training-loop speed (ours)",
        "",
        f"{info['cpus']} CPUs, {info['torch_threads']} torch threads; {sizes} sizes; {when}; "
        f"commit {version}; `{command}`.",
        "",
        "ratio = rate / limit; overhead_s = a call's seconds beyond its work at the steady "
        "rate (process start-up, imports, env builds, final writes). "
        "See benchmark/diagnostics/speed.py.",
        "",
        table(rows),
        "",
    ]
    atomic_write_bytes(md, "\n".join(lines).encode())
    return [csv, md]


def main(args: argparse.Namespace) -> int:
    from benchmark.core.runs import results_root

    figures = speed.check_figures(args.only or speed.FIGURES)  # before anything runs
    if args.threads < 0:
        raise UsageError(f"--threads must be >= 0, got {args.threads}")
    sizes = "quick" if args.quick else "default"
    rows = speed.measure(
        figures,
        speed.QUICK if args.quick else speed.DEFAULT,
        threads=args.threads,
        progress=not args.no_progress,
    )
    command = "python -m benchmark " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    # The full report is speed.csv; a report of some figures (--only) gets a file of its
    # own (speed-matchers.csv), so it never replaces the full one.
    stem = "speed" if args.only is None else "-".join(["speed", *figures])
    written = write(
        rows,
        results_root() / "speed",
        sizes=sizes,
        command=command,
        threads=args.threads,
        stem=stem,
    )
    info = machine(args.threads)
    print(f"{info['cpus']} CPUs, {info['torch_threads']} torch threads, {sizes} sizes")
    print(table(rows))
    print("wrote " + " and ".join(str(p) for p in written))
    return 0
