"""``benchmark run``: train (if the agent learns), evaluate and record one run.

Everything the user typed is checked before anything is created on disk: task, agent
and variant, trainer, profile, every ``--set`` key and value, the rendering device, and
whether a run with this identity is already recorded.
"""

from __future__ import annotations

import argparse
import functools
import os
import time

from benchmark.core import config as config_mod
from benchmark.core import graphics, records
from benchmark.core.errors import UsageError
from benchmark.core.registry import (
    AGENTS,
    TASKS,
    TRAINERS,
    resolve_agent,
)
from benchmark.validation import add_identity_arguments, resolve_config

NAME = "run"
HELP = "train and/or evaluate one (task, agent[:variant], trainer, profile, seed) and record it"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_identity_arguments(parser)
    parser.add_argument("--resume", action="store_true", help="continue an interrupted run")
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a recorded run (the old record is moved to results/runs/.replaced/)",
    )
    parser.add_argument(
        "--skip-recorded",
        action="store_true",
        help="if this run is already recorded, print it and stop; if interrupted, resume it",
    )
    parser.add_argument(
        "--dry-run",
        action="store_true",
        help="check the command (every name, --set value and flag) and print the run it "
        "would record; create nothing",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def _train_and_evaluate(cfg, run, task, agent_spec, agent_factory, trainer_fn, args) -> None:
    from benchmark import evaluation, reporting

    start = time.perf_counter()
    if trainer_fn is not None:
        make_agent = trainer_fn(cfg, run, progress=not args.no_progress)
    else:  # a partial, not a closure: evaluation workers must be able to unpickle it
        make_agent = functools.partial(agent_factory, seed=cfg.seed)

    controls = cfg.eval.controls if agent_spec.trainable else ()  # learned agents only
    episodes = evaluation.evaluate_with_controls(
        cfg, task, make_agent, controls=controls, progress=not args.no_progress
    )
    wall = time.perf_counter() - start
    reporting.record_evaluation(run, episodes, wall_seconds=wall)
    from benchmark.report.curves import plot_run

    try:  # curve.png beside curve.csv, for runs that trained; never fails a finished run
        plot_run(run.path)
    except Exception as err:  # noqa: BLE001 - a picture is not worth losing the run's exit
        print(f"warning: no curve.png for {run.id}: {err}")


def _check_checkpoints(path, cfg: config_mod.RunConfig) -> None:
    """Before a resume touches the record: each checkpoint loads and is this run's."""
    checkpoints = sorted(path.glob("checkpoint*.pt"))
    if checkpoints:
        from baselines import checkpoint as ckpt

        for file in checkpoints:
            ckpt.load(file, expect=config_mod.to_dict(cfg))


def _describe(cfg: config_mod.RunConfig, run, action: str) -> None:
    """``--dry-run``: the run's id, where it would be recorded, what is there now and
    what the command would do with it (``action``: "redone", "resumed" or "")."""
    from benchmark.core.runs import overrides

    state = "recorded" if run.finished else "unfinished" if run.path.exists() else "not recorded"
    changed = overrides(cfg)
    sets = ", ".join(f"{k}={v}" for k, v in changed.items()) or "none (the profile's run)"
    would = f"; it would be {action}" if action else ""
    print(f"run {run.id} -> {run.path}: {state}{would}; overrides: {sets}")


def main(args: argparse.Namespace) -> int:
    cfg = resolve_config(args)
    if cfg.trainer == "ddppo" and not args.dry_run:
        from baselines.trainers.distributed import require_torchrun

        require_torchrun()  # before a run directory exists
    task = TASKS.get(cfg.task)
    agent_spec, _ = resolve_agent(cfg.agent)
    # Fail on anything missing before a run directory exists.
    graphics.require(task.renderer)
    trainer_fn = TRAINERS.load(cfg.trainer) if cfg.trainer != "none" else None
    agent_factory = AGENTS.load(agent_spec.name)
    TASKS.load(task.name)
    if cfg.trainer == "ppo-ft" or cfg.ppo.init_from:
        from baselines.trainers.ppo import with_init_source

        cfg = with_init_source(cfg)  # the source run is there, this agent's; config names it

    from benchmark import reporting
    from benchmark.core.runs import Run, overrides, provenance, results_root, run_id

    if cfg.trainer == "ddppo" and int(os.environ.get("RANK", "0")) != 0 and not args.dry_run:
        # DD-PPO workers other than rank 0 train but record nothing and do not evaluate.
        trainer_fn(cfg, None, progress=False)
        return 0

    existing = Run(results_root() / "runs" / run_id(cfg), cfg)
    resume, overwrite, note = args.resume, args.overwrite, ""
    if args.skip_recorded:
        if existing.finished:
            records.read_summary(existing.path)  # a record that does not read back: one line
        legacy = provenance(existing.path).overrides if existing.finished else {}
        if existing.finished and not (legacy and not overrides(cfg)):
            print(f"run {existing.id} already recorded; not rerun")
            print(reporting.summary_table(existing))
            return 0
        staged = existing.path.parent / ".replacing" / existing.id
        if legacy:  # recorded with --set under the profile's own id, before ids held them
            note = (
                f"run {existing.id} is redone: it was recorded with --set "
                f"{', '.join(f'{k}={v}' for k, v in legacy.items())}, which is not the "
                f"profile's run (the old record moves to runs/.replaced/)"
            )
            overwrite = not any(staged.glob("checkpoint*.pt"))  # else: resume the redo
        resume = existing.path.exists() and not overwrite
    if args.dry_run:
        _describe(cfg, existing, "redone" if overwrite else "resumed" if resume else "")
        return 0
    if note:
        print(note)
    run = Run.open(
        cfg,
        resume=resume,
        overwrite=overwrite,
        check=functools.partial(_check_checkpoints, cfg=cfg),
    )
    replacing = f" (replaces {run.home} once finished)" if run.home else ""
    print(f"run {run.id} -> {run.path}{replacing}")
    try:
        _train_and_evaluate(cfg, run, task, agent_spec, agent_factory, trainer_fn, args)
    except BaseException as err:
        # A bad value found late is still one line: the set-aside then says nothing.
        run.abandon(quiet=isinstance(err, UsageError))
        raise
    print(reporting.summary_table(run))
    return 0
