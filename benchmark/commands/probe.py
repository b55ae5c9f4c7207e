"""``benchmark probe``: the goal-prompting probe (``benchmark/diagnostics/probe.py``) for
one or every learned variant, as one table under ``results/probe/``.

Each agent's row is replaced when it is probed again and kept otherwise, so
``probe --agent ablations`` (the ablation tables' variants) or ``--agent all`` builds the
whole table and ``probe --agent mf:depth2`` updates one row. Rows carry the command that
made them; the report (``benchmark/diagnostics/probe_report.py``) is rewritten from all
of them each time.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from benchmark.core.argtypes import at_least, resolution
from benchmark.core.errors import UsageError
from benchmark.core.registry import AGENTS, load_builtins, resolve_agent

NAME = "probe"
HELP = "a static test of goal prompting: predict goal bearing/distance/stop from (view, goal)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--agent",
        action="append",
        required=True,
        help="agent[:variant] of a learned agent (repeatable), 'ablations' (the ImageNav "
        "ablation tables' variants) or 'all'",
    )
    parser.add_argument("--dataset", default="rooms", help="scenes (default: rooms)")
    parser.add_argument("--pairs", type=at_least(1), default=4000, help="training pairs")
    parser.add_argument(
        "--val-pairs", type=at_least(1), default=1000, help="held-out pairs (val scenes)"
    )
    parser.add_argument("--epochs", type=at_least(1), default=4)
    parser.add_argument("--resolution", type=resolution, default=64)
    parser.add_argument("--seed", type=at_least(0), default=0)
    parser.add_argument("--no-progress", action="store_true")


def _agents(names: list[str]) -> list[str]:
    load_builtins()
    if names == ["ablations"]:  # the rows of the ImageNav ablation tables
        from benchmark.diagnostics.probe_report import ablation_sections

        return list(dict.fromkeys(a for _, agents in ablation_sections() for a in agents))
    if names == ["all"]:
        return [
            a if v == "default" else f"{a}:{v}"
            for a in AGENTS.names()
            for v in AGENTS.get(a).variants
            if AGENTS.get(a).trainable
        ]
    out = []
    for name in names:
        spec, variant = resolve_agent(name)
        if not spec.trainable:
            raise UsageError(
                f"agent '{spec.name}' is a reference agent; the probe trains a "
                "learned agent's fusion block"
            )
        out.append(spec.name if variant == "default" else f"{spec.name}:{variant}")
    return out


def main(args: argparse.Namespace) -> int:
    from tasks.houses import dataset as dataset_spec

    agents = _agents(args.agent)

    spec = dataset_spec(args.dataset)
    if "train" not in spec.splits or "val" not in spec.splits:
        raise UsageError(f"dataset '{args.dataset}' needs train and val splits for the probe")

    import pandas as pd

    from benchmark.core.runs import atomic_write_bytes, results_root
    from benchmark.diagnostics import probe, probe_report

    progress = not args.no_progress
    train = probe.cached_pairs(
        args.dataset, "train", args.pairs, args.resolution, args.seed, progress
    )
    val = probe.cached_pairs(
        args.dataset, "val", args.val_pairs, args.resolution, args.seed, progress
    )
    out_dir = results_root() / "probe" / f"{args.dataset}-{args.resolution}px"
    path = out_dir / "probe.csv"
    table = pd.read_csv(path) if path.exists() else pd.DataFrame()
    command = "python -m benchmark " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    for agent in agents:
        row, predicted = probe.probe(
            agent, train, val, epochs=args.epochs, seed=args.seed, progress=progress
        )
        row.update(seed=args.seed, epochs=args.epochs, command=command)
        probe_report.save_predictions(out_dir, agent, predicted, val)
        if len(table):
            table = table[table["agent"] != agent]
        table = pd.concat([table, pd.DataFrame([row])], ignore_index=True)
        atomic_write_bytes(path, table.to_csv(index=False).encode())
        print(
            f"{agent}: "
            + ", ".join(
                f"{k} {row[f'{k}_bacc']:.3f} [{row[f'{k}_lo']:.3f}, {row[f'{k}_hi']:.3f}] "
                f"(chance {row[f'{k}_chance']:.3f})"
                for k in probe.HEADS
            )
            + f" ({row['seconds']:.0f} s)"
        )
    intro = (
        "Each variant's fusion block + a small head, trained on static (view, goal) pairs "
        "of the training scenes and scored on the val scenes: balanced accuracy (mean "
        "recall over the classes; answering one label always scores the chance beside it) "
        "[95% interval, val goals resampled]. See benchmark/diagnostics/probe.py and "
        "probe_report.py; predictions per variant in preds/."
    )
    title = f"Goal-prompting probe on {args.dataset} (ours; {args.resolution}x{args.resolution})"
    md = probe_report.report(table, out_dir, results_root() / "runs", title, intro)
    atomic_write_bytes(out_dir / "probe.md", md.encode())
    print(f"wrote {path} and {out_dir / 'probe.md'}")
    return 0
