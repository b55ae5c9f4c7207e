"""``benchmark run``: train (if the agent learns), evaluate and record one run.

Everything the user typed is checked before anything is created on disk: task, agent
and variant, trainer, profile, every ``--set`` key and value, the rendering device, and
whether a run with this identity is already recorded.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time

from benchmark.core import config as config_mod
from benchmark.core import graphics
from benchmark.core.argtypes import RESOLUTION
from benchmark.core.errors import UnknownNameError, UsageError
from benchmark.core.registry import (
    AGENTS,
    PROFILES,
    TASKS,
    TRAINERS,
    default_trainer,
    load_builtins,
    resolve_agent,
)

NAME = "run"
HELP = "train and/or evaluate one (task, agent[:variant], trainer, profile, seed) and record it"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, help="task name (see 'benchmark list')")
    parser.add_argument("--agent", required=True, help="agent[:variant] (see 'benchmark list')")
    parser.add_argument(
        "--trainer",
        default=None,
        help="ppo, ddppo, bc or dagger (default: the profile's for the task, else the task's: "
        "ppo for navigation, dagger for rearrange; the mini profile uses dagger everywhere)",
    )
    parser.add_argument("--profile", default="paper", help="smoke, mini or paper (default: paper)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field, e.g. --set ppo.lr=1e-4 (repeatable)",
    )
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
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def resolve_config(args: argparse.Namespace) -> config_mod.RunConfig:
    """Check every name and override in ``args``; return the resolved config."""
    load_builtins()
    task = TASKS.get(args.task)
    agent_spec, variant = resolve_agent(args.agent)
    profile = PROFILES.get(args.profile)
    if agent_spec.trainable:
        trainer = args.trainer or default_trainer(profile.name, task.name)
        TRAINERS.get(trainer)
    else:
        if args.trainer not in (None, "none"):
            raise UsageError(
                f"agent '{agent_spec.name}' is a reference agent and is not trained; "
                f"drop --trainer {args.trainer}"
            )
        trainer = "none"
    agent = agent_spec.name if variant == "default" else f"{agent_spec.name}:{variant}"
    cfg = config_mod.RunConfig(
        task=task.name, agent=agent, trainer=trainer, profile=profile.name, seed=args.seed
    )
    cfg = config_mod.apply_overrides(cfg, profile.resolved(task.name))
    cfg = config_mod.apply_overrides(cfg, config_mod.parse_set_args(args.overrides))
    check_values(cfg, task)
    return cfg


#: ``--set`` key -> (lowest, highest) allowed value (None = unbounded); the type is the
#: field's own (checked by ``config.parse_value``). A value outside fails before anything runs.
RANGES: dict[str, tuple[float | None, float | None]] = {
    "seed": (0, None),
    "env.resolution": RESOLUTION,
    "env.max_episode_steps": (1, None),
    "env.eval_max_episode_steps": (1, None),
    "env.train_episodes_per_scene": (1, None),
    "env.train_scenes": (1, None),
    "env.train_scene_repeat_episodes": (1, None),
    "env.max_decisions": (1, None),
    "ppo.lr": (1e-12, None),
    "ppo.eps": (1e-12, None),
    "ppo.clip_param": (1e-12, None),
    "ppo.ppo_epoch": (1, None),
    "ppo.num_mini_batch": (1, None),
    "ppo.num_steps": (1, None),
    "ppo.value_loss_coef": (0, None),
    "ppo.entropy_coef": (0, None),
    "ppo.max_grad_norm": (1e-12, None),
    "ppo.gamma": (0, 1),
    "ppo.tau": (0, 1),
    "ppo.sync_frac": (0, 1),
    "ppo.num_envs": (1, None),
    "ppo.critic_warmup_updates": (0, None),
    "train.total_steps": (1, None),
    "train.checkpoint_interval": (1, None),
    "train.log_interval": (1, None),
    "il.demos": (1, None),
    "il.lr": (1e-12, None),
    "il.batch_episodes": (1, None),
    "il.bptt": (1, None),
    "il.epochs": (1, None),
    "il.dagger_epochs": (0, None),
    "il.dagger_iterations": (0, None),
    "il.dagger_episodes": (1, None),
    "il.dagger_beta0": (0, 1),
    "il.dagger_beta_decay": (0, 1),
    "il.demo_noise": (0, 1),
    "il.shift_px": (0, None),
    "il.record_workers": (1, None),
    "il.record_envs": (1, None),
    "eval.episodes_per_difficulty": (1, None),
    "eval.workers": (1, None),
    "eval.temperature": (1e-3, 100.0),
}


def _field(cfg: config_mod.RunConfig, key: str):
    obj = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def _train_and_evaluate(cfg, run, task, agent_spec, agent_factory, trainer_fn, args) -> None:
    from benchmark import evaluation, reporting

    start = time.perf_counter()
    if trainer_fn is not None:
        make_agent = trainer_fn(cfg, run, progress=not args.no_progress)
    else:  # a partial, not a closure: evaluation workers must be able to unpickle it
        make_agent = functools.partial(agent_factory, seed=cfg.seed)

    controls = cfg.eval.controls if agent_spec.trainable else ()  # learned agents only
    episodes = evaluation.evaluate_with_controls(cfg, task, make_agent, controls=controls,
                                                 progress=not args.no_progress)  # fmt: skip
    wall = time.perf_counter() - start
    reporting.record_evaluation(run, episodes, wall_seconds=wall)
    from benchmark.curves import plot_run

    try:  # curve.png beside curve.csv, for runs that trained; never fails a finished run
        plot_run(run.path)
    except Exception as err:  # noqa: BLE001 - a picture is not worth losing the run's exit
        print(f"warning: no curve.png for {run.id}: {err}")


def _set_aside_if_nothing_to_resume(run, quiet: bool = False) -> None:
    """A run that failed (or was stopped) before its first checkpoint has nothing to
    resume: move it to ``runs/.failed/`` so that the same command can simply be rerun.
    Never raises: the original error (and its exit code) is what the user must see."""
    import datetime as dt
    import shutil

    from benchmark.core.runs import release_lock

    try:
        if run.finished or any(run.path.glob("checkpoint*.pt")):
            return
        stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        aside = run.path.parent / ".failed" / f"{run.path.name}.{stamp}"
        aside.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(run.path), str(aside))
        release_lock(run.path)
    except Exception as err:  # noqa: BLE001 - see the docstring
        print(f"warning: could not move the failed attempt {run.path} aside: {err}",
              file=sys.stderr)  # fmt: skip
        return
    if not quiet:  # on stdout: stderr keeps the one line that says what went wrong
        print(f"the failed attempt had no checkpoint to resume from; it was moved to {aside}")


def _check_checkpoints(path, cfg: config_mod.RunConfig) -> None:
    """Before a resume touches the record: each checkpoint loads and is this run's."""
    checkpoints = sorted(path.glob("checkpoint*.pt"))
    if checkpoints:
        from baselines import checkpoint as ckpt

        for file in checkpoints:
            ckpt.load(file, expect=config_mod.to_dict(cfg))


def check_values(cfg: config_mod.RunConfig, task, training: bool = True) -> None:
    """Range and membership checks that a field's type cannot express (one-line errors);
    ``training=False`` (``benchmark eval``): the training dataset is not the task's to use."""
    from baselines.policy import MEMORIES
    from baselines.trainers.imitation import LR_SCHEDULES
    from benchmark.evaluation import CONTROLS, eval_splits
    from tasks.houses import DATASETS

    keys = config_mod.settable_keys(cfg)
    for key, (lo, hi) in RANGES.items():
        if key.startswith("env.") and key not in keys:  # another task's env section
            continue
        value = _field(cfg, key)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            rule = (f">= {lo:g}" if hi is None else f"<= {hi:g}" if lo is None
                    else f"in [{lo:g}, {hi:g}]")  # fmt: skip
            flag = "--seed " if key == "seed" else f"--set {key}="
            raise UsageError(f"{flag}{value}: must be {rule}")
    for control in cfg.eval.controls:
        if control not in CONTROLS:
            raise UnknownNameError("control", control, CONTROLS, where="in eval.controls")
    if cfg.il.memory not in MEMORIES:
        raise UnknownNameError("policy memory", cfg.il.memory, MEMORIES, where="in il.memory")
    if cfg.il.class_weighting not in ("none", "inv_sqrt"):
        raise UnknownNameError("class weighting", cfg.il.class_weighting, ("none", "inv_sqrt"),
                               where="in il.class_weighting")  # fmt: skip
    if cfg.il.lr_schedule not in LR_SCHEDULES:
        raise UnknownNameError("learning-rate schedule", cfg.il.lr_schedule, LR_SCHEDULES,
                               where="in il.lr_schedule")  # fmt: skip
    train = getattr(cfg.env, "train_dataset", None)
    if train in DATASETS and cfg.trainer != "none" and training:
        try:
            cfg.env.check_split(train, "train", cfg.task)
        except UsageError as err:
            raise UsageError(f"--set env.train_dataset: {err}") from None
    from tasks.episodes import GOAL_VIEW_TASKS

    if getattr(cfg.env, "train_goal_min_wall", 0.0) > 0 and cfg.task not in GOAL_VIEW_TASKS:
        raise UsageError(f"--set env.train_goal_min_wall: goal images facing a wall are "
                         f"filtered for the tasks whose goal camera is the agent's "
                         f"({', '.join(GOAL_VIEW_TASKS)}); not '{cfg.task}'")  # fmt: skip
    if train in DATASETS:
        bins = DATASETS[train].difficulties
        for d in cfg.env.train_difficulties:
            if d not in bins:
                where = f"of dataset '{train}' in env.train_difficulties"
                raise UnknownNameError("bin", d, bins, where=where)
    for name, split in eval_splits(cfg, task):
        try:
            cfg.env.check_split(name, split, cfg.task)
        except UsageError as err:
            if not cfg.eval.splits:  # the task's own splits: not the user's to fix
                raise
            raise UsageError(f"--set eval.splits: {err}") from None
    if cfg.eval.difficulties:
        for name, _split in eval_splits(cfg, task):
            bins = DATASETS[name].difficulties if name in DATASETS else ()
            if not set(cfg.eval.difficulties) & set(bins):
                raise UsageError(
                    f"--set eval.difficulties={','.join(cfg.eval.difficulties)}: dataset "
                    f"'{name}' has none of these bins (it has: {', '.join(bins) or 'none'})"
                )


def main(args: argparse.Namespace) -> int:
    cfg = resolve_config(args)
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

    if cfg.trainer == "ddppo" and int(os.environ.get("RANK", "0")) != 0:
        # DD-PPO workers other than rank 0 train but record nothing and do not evaluate.
        trainer_fn(cfg, None, progress=False)
        return 0

    resume, overwrite = args.resume, args.overwrite
    if args.skip_recorded:
        existing = Run(results_root() / "runs" / run_id(cfg), cfg)
        legacy = provenance(existing.path).overrides if existing.finished else {}
        if existing.finished and not (legacy and not overrides(cfg)):
            print(f"run {existing.id} already recorded; not rerun")
            print(reporting.summary_table(existing))
            return 0
        if legacy:  # recorded with --set under the profile's own id, before ids held them
            print(f"run {existing.id} is redone: it was recorded with --set "
                  f"{', '.join(f'{k}={v}' for k, v in legacy.items())}, which is not the "
                  f"profile's run (the old record moves to runs/.replaced/)")  # fmt: skip
            overwrite = True
        resume = existing.path.exists() and not overwrite
    run = Run.open(cfg, resume=resume, overwrite=overwrite,
                   check=functools.partial(_check_checkpoints, cfg=cfg))  # fmt: skip
    print(f"run {run.id} -> {run.path}")
    try:
        _train_and_evaluate(cfg, run, task, agent_spec, agent_factory, trainer_fn, args)
    except BaseException as err:
        # A bad value found late is still one line: the set-aside then says nothing.
        _set_aside_if_nothing_to_resume(run, quiet=isinstance(err, UsageError))
        raise
    print(reporting.summary_table(run))
    return 0
