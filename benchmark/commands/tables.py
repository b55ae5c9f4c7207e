"""``benchmark tables``: rebuild results/tables/ from recorded runs and results/paper/."""

from __future__ import annotations

import argparse

from benchmark.core.registry import PROFILES, load_builtins

NAME = "tables"
HELP = "regenerate the paper's tables from recorded runs (ours beside the paper's numbers)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--profile", default=None, help="only use runs of this profile (default: all runs)"
    )
    parser.add_argument(
        "--include-dirty",
        action="store_true",
        help="also print records made from an uncommitted tree (marked)",
    )
    parser.add_argument(
        "--include-overrides",
        action="store_true",
        help="also print records made with --set overrides (marked)",
    )


def main(args: argparse.Namespace) -> int:
    load_builtins()
    if args.profile is not None:
        PROFILES.get(args.profile)
    from benchmark.core.runs import results_root
    from benchmark.diagnostics import speed_table
    from benchmark.report.table_defs import TABLES
    from benchmark.report.tables import build_all, tables_dir

    include = frozenset(
        name
        for name, on in (("dirty", args.include_dirty), ("overrides", args.include_overrides))
        if on
    )
    written = build_all(TABLES, profile=args.profile, include=include)
    root = results_root()
    out_dir = tables_dir(root, args.profile)
    written += speed_table.build(root, out_dir)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
