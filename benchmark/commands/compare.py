"""``benchmark compare``: two recipes' runs, paired on their shared evaluation episodes.

Each side is one run record or more (a recipe over seeds); per split the command prints
each side's mean over its seeds, the per-seed means, and ``A - B`` with the 95% interval
and p-value of the paired hierarchical bootstrap the tables' verdicts use
(``benchmark/report/claims.py``, ``docs/statistics.md``): seeds, then the shared episodes
within a seed, the pairing kept. Sides without shared episodes fall back to the unpaired
test, and the row says so. Shuffled-goal control episodes are left out of the difference
and shown beside it.

Example (an experiment's fixed-turn expert against the profile's own EF seeds)::

    python -m benchmark compare \\
        --a results/experiments/fixed-turn/runs/imagenav__ef__dagger__mini__seed0__set-00e65f03 \\
        --b results/runs/imagenav__ef__dagger__mini__seed0 --label-a fixed-turn --label-b EF
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import pandas as pd

from benchmark.core.errors import UsageError
from benchmark.core.records import RecordError

NAME = "compare"
HELP = "two recipes' runs, paired on their shared episodes: A - B per split with its 95% CI"

METRICS = ("success", "spl", "soft_spl", "distance_to_goal", "num_steps", "collisions")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    for side in ("a", "b"):
        parser.add_argument(
            f"--{side}",
            action="append",
            required=True,
            type=Path,
            help=f"a run record of side {side.upper()}; repeatable (one per seed)",
        )
        parser.add_argument(f"--label-{side}", default=side.upper(), help="its column name")
    parser.add_argument(
        "--metric", default="success", help=f"per-episode column: {', '.join(METRICS)}"
    )
    parser.add_argument(
        "--split",
        action="append",
        default=[],
        help="DATASET/SPLIT to compare, e.g. rooms/val (repeatable; default: every shared one)",
    )
    parser.add_argument("--out", type=Path, default=None, help="also write the table here (.md)")


def _side(paths: list[Path], metric: str) -> pd.DataFrame:
    from benchmark.report.loading import read_record

    frames = []
    for path in paths:
        if not (path / "episodes.parquet").is_file():
            raise UsageError(f"{path}: not a finished run record (no episodes.parquet)")
        try:
            _, df = read_record(path)
        except RecordError as err:
            raise UsageError(f"{path}: unreadable record: {err}") from None
        if df is None or metric not in df:
            has = ", ".join(m for m in METRICS if df is not None and m in df)
            raise UsageError(f"--metric {metric}: not a column of {path.name}; it has {has}")
        df = df.assign(run_dir=str(path), split_name=df["dataset"] + "/" + df["split"])
        frames.append(df)
    names = [Path(f["run_dir"].iloc[0]).name for f in frames]
    if len(set(names)) < len(names):
        raise UsageError(f"one run given twice on a side: {sorted(names)}")
    return pd.concat(frames, ignore_index=True)


def table(a: pd.DataFrame, b: pd.DataFrame, metric: str, splits: list[str], labels) -> str:
    """The comparison as a markdown table (scale: % for rates, else the metric's unit)."""
    from benchmark.report.claims import compare

    rate = metric in ("success", "spl", "soft_spl")
    scale = 100.0 if rate else 1.0
    rows = []
    for split in splits:
        parts, controls = [], []
        for side in (a, b):
            here = side[side["split_name"] == split]
            control = here["control"].fillna("") if "control" in here else ""
            parts.append(here[control == ""])
            shuffled = here[control != ""]
            controls.append(f"{scale * shuffled[metric].mean():.1f}" if len(shuffled) else "-")
        seeds = [
            " / ".join(f"{scale * g[metric].mean():.1f}" for _, g in p.groupby("run_dir"))
            for p in parts
        ]
        d = compare(parts[0], parts[1], metric)
        kind = "paired" if d.paired else "unpaired (no shared episodes)"
        rows.append(
            {
                "split": f"`{split}`",
                labels[0]: f"{scale * parts[0][metric].mean():.1f} ({seeds[0]})",
                labels[1]: f"{scale * parts[1][metric].mean():.1f} ({seeds[1]})",
                f"{labels[0]} - {labels[1]} [95% CI]": (
                    f"{scale * d.diff:+.1f} [{scale * d.lo:+.1f}, {scale * d.hi:+.1f}]"
                ),
                "p": f"{d.p:.3f}",
                "test": f"{kind}, {d.episodes} episodes, {d.seeds[0]} / {d.seeds[1]} seeds",
                "shuffled goal (A / B)": " / ".join(controls),
            }
        )
    return pd.DataFrame(rows).to_markdown(index=False)


def main(args: argparse.Namespace) -> int:
    from benchmark.core.runs import atomic_write_bytes

    if args.metric not in METRICS:
        raise UsageError(f"--metric {args.metric}: unknown; valid: {', '.join(METRICS)}")
    a, b = (_side(paths, args.metric) for paths in (args.a, args.b))
    shared = sorted(set(a["split_name"]) & set(b["split_name"]))
    for split in args.split:
        if split not in shared:
            raise UsageError(
                f"--split {split}: not a split both sides have; shared: {', '.join(shared)}"
            )
    if not shared:
        raise UsageError("the two sides share no evaluation split")
    labels = (args.label_a, args.label_b)
    if labels[0] == labels[1]:
        raise UsageError(f"--label-a and --label-b are both '{labels[0]}'")
    command = "python -m benchmark " + " ".join(shlex.quote(x) for x in sys.argv[1:])
    unit = "%" if args.metric in ("success", "spl", "soft_spl") else "per episode"
    md = (
        f"`{command}`\n\n{args.metric} ({unit}): mean over the seeds (per-seed means); "
        "difference by the paired hierarchical bootstrap over seeds, then shared "
        "episodes (benchmark/report/claims.py)\n\n"
        + table(a, b, args.metric, args.split or shared, labels)
        + "\n"
    )
    print(md)
    if args.out:
        atomic_write_bytes(args.out, md.encode())
        print(f"wrote {args.out}")
    return 0
