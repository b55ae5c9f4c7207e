"""``benchmark report``: a static HTML page of every table, its verdicts, curves, records
and episode videos (``benchmark/report/html.py``), at ``results/report/[PROFILE/]index.html``.
"""

from __future__ import annotations

import argparse

from benchmark.core.registry import PROFILES, load_builtins

NAME = "report"
HELP = "write results/report/index.html: the tables, verdicts, curves, records and videos"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--profile", default=None, help="only this profile's runs (default: all runs)"
    )


def main(args: argparse.Namespace) -> int:
    load_builtins()
    if args.profile is not None:
        PROFILES.get(args.profile)
    from benchmark.core.runs import results_root
    from benchmark.report import html
    from benchmark.report.table_defs import TABLES

    path = html.build(TABLES, results_root(), args.profile, echo=lambda _: None)
    print(f"wrote {path} (open it in a browser: file://{path.resolve()})")
    return 0
