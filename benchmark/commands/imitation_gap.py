"""``benchmark imitation-gap``: where the oracle's labels rest on what the learner cannot see
(``benchmark/diagnostics/imitation_gap.py``); written to ``results/imitation_gap/``.

Two measurements, with privileged geometry (for analysis only):

- frames of the mini demonstration recipe (``--episodes`` training episodes, DART noise):
  the share whose goal is out of view or behind a wall, the oracle's label mix there, and,
  with ``--model``, a shipped model's accuracy and how often it turns the other way;
- the recorded Table 3 runs of ``--profile`` on ``rooms/val``: success per episode shape
  (straight or detour) and per goal-in-view at the start, over seeds.

Example: ``python -m benchmark imitation-gap --model
results/models/imagenav__ef__dagger__mini__seed0``.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from benchmark.core.argtypes import in_range
from benchmark.core.errors import UsageError

NAME = "imitation-gap"
HELP = "share of oracle labels the learner cannot see the reason for, and SR split by it"

#: Table 3's agents (``benchmark/report/table_defs.py`` FUSION), by run-id agent field.
AGENTS = {
    "ef": "FGPrompt-EF",
    "mf": "FGPrompt-MF",
    "sf": "FGPrompt-SF",
    "baseline": "late fusion",
    "blind": "blind",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--episodes",
        type=in_range(1, 100_000),
        default=200,
        help="training episodes to sample frames from (default 200)",
    )
    parser.add_argument("--model", default=None, help="a shipped model folder (results/models/)")
    parser.add_argument("--profile", default="mini", help="whose Table 3 runs (default mini)")
    parser.add_argument("--split", default="rooms/val", help="their evaluation split")
    parser.add_argument("--no-progress", action="store_true", help="(no progress bars here)")


def main(args: argparse.Namespace) -> int:
    from pathlib import Path

    from benchmark.core.runs import atomic_write_bytes, results_root
    from benchmark.diagnostics import imitation_gap as gap

    model = Path(args.model) if args.model else None
    if model is not None and not (model / "config.json").is_file():
        raise UsageError(
            f"--model {args.model}: not a model folder (no config.json); "
            "see results/models/ or 'benchmark export'"
        )
    root = results_root()
    runs = root / "runs"
    records = {
        label: sorted(runs.glob(f"imagenav__{agent}__*__{args.profile}__seed[0-9]"))
        for agent, label in AGENTS.items()
    }
    records = {
        k: [p for p in v if (p / "summary.json").exists() and "__ppo" not in p.name]
        for k, v in records.items()
    }
    if not any(records.values()):
        raise UsageError(f"no recorded imagenav runs of profile '{args.profile}' under {runs}")
    frames = gap.sample_frames(args.episodes, model=model)
    summary = gap.frame_summary(frames)
    dataset, split = args.split.split("/", 1)
    cfg = gap.mini_config()
    geometry = gap.episode_geometry(
        dataset, split, cfg.eval.episodes_per_difficulty, cfg.eval.difficulties
    )
    sr = gap.sr_by_group({k: v for k, v in records.items() if v}, geometry, args.split)
    out = root / "imitation_gap"
    command = "python -m benchmark " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    atomic_write_bytes(out / "frames_summary.csv", summary.to_csv(index=False).encode())
    atomic_write_bytes(out / "sr_by_group.csv", sr.to_csv(index=False).encode())
    md = _markdown(command, frames, summary, sr, model)
    atomic_write_bytes(out / "imitation_gap.md", md.encode())
    gap.figure(sr, out / "sr_by_group.png")
    print(md)
    print(f"wrote {out}/imitation_gap.md, frames_summary.csv, sr_by_group.csv, sr_by_group.png")
    return 0


def _markdown(command, frames, summary, sr, model) -> str:
    hidden = 1 - frames["visible"].mean()
    turns = frames["label"].isin(["LEFT", "RIGHT"])
    hidden_turns = (turns & ~frames["visible"]).sum() / max(turns.sum(), 1)
    cells = sr.assign(
        sr=[
            f"{m:.1f} [{lo:.1f}, {hi:.1f}]"
            for m, lo, hi in zip(sr["sr"], sr["lo"], sr["hi"], strict=True)
        ]
    )
    wide = cells.pivot_table(index="agent", columns="group", values="sr", aggfunc="first")
    return (
        f"# The imitation gap (ours)\n\n`{command}`\n\n"
        f"Frames: {len(frames)} oracle-labelled frames of {frames['episode'].nunique()} training "
        f"episodes of the mini demonstration recipe (DART noise). The goal is out of view or "
        f"behind a wall in {100 * hidden:.1f}% of them, and in {100 * hidden_turns:.1f}% of the "
        "oracle's turns (LEFT/RIGHT). In view = inside the 90-degree field of view and no wall "
        "between (furniture ignored); straight = geodesic within 10% of the straight line."
        + (f" Predictions: {model}." if model is not None else "")
        + "\n\n"
        + summary.round(3).to_markdown(index=False)
        + "\n\nSR % [95% hierarchical bootstrap CI] of the recorded runs, per episode group "
        f"({sr['split'].iloc[0] if len(sr) else '-'}; seeds and episodes per group in "
        "sr_by_group.csv):\n\n" + wide.to_markdown() + "\n"
    )
