"""``benchmark sweep``: every run and evaluation behind the tables, then the tables.

Prints the plan first (how many steps, how many are recorded, the estimated time of the
rest from the recorded steps' wall times), runs what is not recorded one step after the
other (``--skip-recorded``: an interrupted run resumes; ``smoke`` redoes everything), goes
on past a failed step and exits 1 if any failed. ``nox -s ablations -- PROFILE [...]``
calls this. See :mod:`benchmark.sweep`.
"""

from __future__ import annotations

import argparse

from benchmark.core.argtypes import at_least
from benchmark.core.errors import UnknownNameError, UsageError
from benchmark.core.registry import PROFILES, load_builtins

NAME = "sweep"
HELP = "run every run/evaluation behind the tables that is not recorded, then the tables"


def seeds(text: str) -> tuple[int, ...]:
    try:
        out = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seeds like 0,1,2, got '{text}'") from None
    if not out or min(out) < 0:
        raise argparse.ArgumentTypeError(f"expected seeds >= 0 like 0,1,2, got '{text}'")
    return tuple(dict.fromkeys(out))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="smoke", help="smoke, mini or paper (default: smoke)")
    parser.add_argument(
        "--only",
        nargs="+",
        default=None,
        metavar="TABLE",
        help="only these tables (names as in results/tables/)",
    )
    parser.add_argument(
        "--seeds",
        type=seeds,
        default=None,
        help="e.g. 0,1,2 (default: 0,1,2 under paper, as the paper reports 3; else 0)",
    )
    parser.add_argument("--dry-run", action="store_true", help="print the plan and stop")
    parser.add_argument(
        "--launcher",
        choices=("local", "slurm", "submitit-local"),
        default="local",
        help="local: one step after the other here, DD-PPO runs under torchrun (default); "
        "slurm: job arrays through submitit (DD-PPO runs as one rank per GPU, other runs, "
        "then evaluations; requeued on timeout); submitit-local: submitit's local executor",
    )
    parser.add_argument("--partition", default=None, help="SLURM partition")
    parser.add_argument("--account", default=None, help="SLURM account")
    parser.add_argument(
        "--timeout-min",
        type=at_least(1),
        default=720,
        help="per job (default 720); a job that reaches it is requeued and resumes",
    )
    parser.add_argument("--nodes", type=at_least(1), default=1, help="nodes per DD-PPO run")
    parser.add_argument(
        "--gpus", type=at_least(0), default=1, help="GPUs per node = DD-PPO ranks (default 1)"
    )
    parser.add_argument("--cpus", type=at_least(1), default=8, help="CPUs per task (default 8)")


def main(args: argparse.Namespace) -> int:
    from benchmark import sweep
    from benchmark.launch import Slurm
    from benchmark.report.table_defs import TABLES
    from benchmark.report.tables import build_all

    load_builtins()
    PROFILES.get(args.profile)
    names = [t.name for t in TABLES]
    for name in args.only or ():
        if name not in names:
            raise UnknownNameError("table", name, names, where="in --only")
    tables = tuple(t for t in TABLES if args.only is None or t.name in args.only)
    chosen = args.seeds or ((0, 1, 2) if args.profile == "paper" else (0,))
    steps = sweep.plan(tables, args.profile, chosen)
    if not steps:
        raise UsageError("nothing to run for these tables")
    print(sweep.describe(steps), flush=True)
    flag = "--overwrite" if args.profile == "smoke" else "--skip-recorded"
    slurm = Slurm(
        partition=args.partition,
        account=args.account,
        nodes=args.nodes,
        gpus=args.gpus,
        cpus=args.cpus,
        timeout_min=args.timeout_min,
    )
    if args.dry_run:
        if args.launcher != "local":
            print(sweep.describe_jobs(steps, flag, slurm))
        return 0
    echo = lambda line: print(line, flush=True)  # noqa: E731
    if args.launcher == "local":
        failed = sweep.run(steps, flag, echo=echo)
    else:
        from benchmark.core.runs import results_root

        cluster = "slurm" if args.launcher == "slurm" else "local"
        failed = sweep.submit(
            steps,
            flag,
            cluster=cluster,
            echo=echo,
            folder=results_root() / "sweeps" / "submitit",
            slurm=slurm,
        )
        if cluster == "slurm":  # the jobs write the records; tables once they are done
            print(f"when the jobs are done: python -m benchmark tables --profile {args.profile}")
            return 0
    build_all(tables, profile=args.profile)
    print(f"sweep: {len(steps)} steps, {failed} failed")
    return 1 if failed else 0
