"""``benchmark list``: every registered task, agent (with variants), trainer and profile."""

from __future__ import annotations

import argparse

from benchmark.core.registry import (
    AGENTS,
    PROFILES,
    TASKS,
    TRAINERS,
    entry_point_exists,
    load_builtins,
    load_entry_point,
)

NAME = "list"
HELP = "list tasks, agents (with variants and parameter counts), trainers and profiles"

_MISSING = " [not implemented in this version]"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--no-params",
        action="store_true",
        help="skip building each agent to count its parameters (faster)",
    )


def main(args: argparse.Namespace) -> int:
    from tasks.houses import DATASETS

    load_builtins()
    print("tasks:")
    for t in TASKS:
        flag = "" if entry_point_exists(t.entry_point) else _MISSING
        print(f"  {t.name:<20} {t.gym_id or '':<28} {t.description}{flag}")
    print("datasets (navigation scenes; rearrange uses its own tabletop layouts):")

    for d in DATASETS.values():
        splits = "/".join(f"{k} {v}" for k, v in d.splits.items())
        print(f"  {d.name:<20} {splits:<28} {d.description}")
    print("agents:")
    for a in AGENTS:
        available = entry_point_exists(a.entry_point)
        counter = None
        wanted = available and a.param_counter and not args.no_params
        if wanted and entry_point_exists(a.param_counter):
            counter = load_entry_point(a.param_counter)
        for variant, desc in a.variants.items():
            label = a.name if variant == "default" else f"{a.name}:{variant}"
            params = f"{counter(a.name, variant) / 1e6:6.2f}M" if counter else " " * 7
            kind = "" if a.trainable else " (reference, no training)"
            head = a.description if variant == "default" else desc
            print(f"  {label:<20} {params} {head}{kind}{'' if available else _MISSING}")
    print("trainers:")
    for tr in TRAINERS:
        flag = "" if entry_point_exists(tr.entry_point) else _MISSING
        print(f"  {tr.name:<20} {tr.description}{flag}")
    print("profiles:")
    for p in PROFILES:
        print(f"  {p.name:<20} {p.description}")
    return 0
