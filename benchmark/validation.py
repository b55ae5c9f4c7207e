"""One validation pass over a resolved run config, before any state exists.

``benchmark run`` and ``benchmark eval`` call :func:`check_values` on the config that the
profile and every ``--set`` resolve to (:func:`resolve_config`, which builds it from a
command's arguments)
before a run directory is created, so a value that would fail later (after a whole
training run, or as a traceback) is one line and exit code 2 now. What it checks, beyond
the field's type (``benchmark.core.values.parse_value``, which also refuses NaN and
infinities):

- each field's own rules, written on the field (``benchmark.core.config.setting``): its
  range (every other integer is at most :data:`MAX_INT`) and the names it may take
  (controls, policy memory, class weighting, learning-rate schedule, precision);
- membership that depends on other fields: the training dataset and its bins, every
  evaluation split and every evaluation bin;
- no repeated item in a list value;
- cross-field rules: a learned agent's image side is a multiple of its encoders'
  downsampling (32), PPO's ``num_envs >= num_mini_batch``;
- the device exists on this machine (``auto``, ``cpu``, ``cuda``, ``cuda:N``).
"""

from __future__ import annotations

import argparse

from benchmark.core import config as config_mod
from benchmark.core.errors import UnknownNameError, UsageError
from benchmark.core.fields import RL_TRAINERS
from benchmark.core.registry import (
    PROFILES,
    TASKS,
    TRAINERS,
    default_trainer,
    load_builtins,
    resolve_agent,
)
from benchmark.core.values import parse_set_args

#: The largest integer a setting may hold: JSON numbers are exact up to 2**53.
MAX_INT = 2**53
#: ``device`` values: ``auto``, or a torch device of these types (``cuda:N`` included).
DEVICE_TYPES = ("cpu", "cuda")


def _field(cfg: config_mod.RunConfig, key: str):
    obj = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def check_values(cfg: config_mod.RunConfig, task, training: bool = True) -> None:
    """Range and membership checks that a field's type cannot express (one-line errors);
    ``training=False`` (``benchmark eval``): the training dataset is not the task's to use."""
    from benchmark.evaluation import eval_splits
    from tasks.houses import DATASETS

    keys = config_mod.settable_keys(cfg)
    rules = config_mod.field_rules(cfg)
    _check_lists(cfg, keys)
    ints = {k for k, hint in keys.items() if hint is int} | {"seed"}
    bounds = {k: (None, MAX_INT) for k in ints}
    for key, rule in rules.items():  # every integer also within the JSON bound
        lo, hi = rule.get("bounds", bounds.get(key, (None, None)))
        if key in ints and (hi is None or hi > MAX_INT):
            hi = MAX_INT
        if lo is not None or hi is not None:
            bounds[key] = (lo, hi)
    for key, (lo, hi) in bounds.items():
        value = _field(cfg, key)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            if hi == MAX_INT:  # the JSON bound, not a setting's own: name the side broken
                hi = None if value < lo else hi
                lo = None if hi is not None else lo
            rule = (
                f">= {lo:g}"
                if hi is None
                else f"<= {hi} (2**53)"
                if hi == MAX_INT
                else f"<= {hi:g}"
                if lo is None
                else f"in [{lo:g}, {hi:g}]"
            )
            flag = "--seed " if key == "seed" else f"--set {key}="
            raise UsageError(f"{flag}{value}: must be {rule}")
    for key, rule in rules.items():  # names: each field's own choices
        if "choices" not in rule:
            continue
        names, noun = rule["choices"]
        value = _field(cfg, key)
        for item in value if isinstance(value, tuple) else (value,):
            if item not in names:
                raise UnknownNameError(noun, item, names, where=f"in {key}")
    if cfg.train.precision == "fp16":  # fp16 needs CUDA: the trainers' own check, now
        from baselines.agents import pick_device
        from baselines.compute import resolve

        resolve(pick_device(cfg.device), cfg.train.precision)
    train = getattr(cfg.env, "train_dataset", None)
    if train in DATASETS and cfg.trainer != "none" and training:
        try:
            cfg.env.check_split(train, "train", cfg.task)
        except UsageError as err:
            raise UsageError(f"--set env.train_dataset: {err}") from None
    from tasks.episodes import GOAL_VIEW_TASKS

    if getattr(cfg.env, "train_goal_min_wall", 0.0) > 0 and cfg.task not in GOAL_VIEW_TASKS:
        raise UsageError(
            f"--set env.train_goal_min_wall: goal images facing a wall are "
            f"filtered for the tasks whose goal camera is the agent's "
            f"({', '.join(GOAL_VIEW_TASKS)}); not '{cfg.task}'"
        )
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
        every = {
            b
            for name, _ in eval_splits(cfg, task)
            if name in DATASETS
            for b in DATASETS[name].difficulties
        }
        for d in cfg.eval.difficulties:
            if d not in every:
                raise UnknownNameError("bin", d, every, where="in eval.difficulties")
    _check_cross_fields(cfg)
    check_device(cfg.device)


def _check_lists(cfg: config_mod.RunConfig, keys: dict) -> None:
    """A list value names each item once (``easy,easy`` is a typo, not a weight)."""
    import typing

    for key, hint in keys.items():
        if typing.get_origin(hint) is not tuple:
            continue
        value = _field(cfg, key)
        repeated = sorted({v for v in value if value.count(v) > 1})
        if repeated:
            raise UsageError(
                f"--set {key}={','.join(value)}: '{repeated[0]}' is listed more than once"
            )


def _check_cross_fields(cfg: config_mod.RunConfig) -> None:
    from baselines.agents import FRAME_STACKS, VARIANTS
    from baselines.encoders import SPATIAL_COMPRESS

    spec, variant = resolve_agent(cfg.agent)
    side = cfg.env.resolution
    if spec.trainable and side % SPATIAL_COMPRESS:
        near = sorted(
            {
                max(SPATIAL_COMPRESS, side // SPATIAL_COMPRESS * SPATIAL_COMPRESS),
                (side // SPATIAL_COMPRESS + 1) * SPATIAL_COMPRESS,
            }
        )
        raise UsageError(
            f"--set env.resolution={side}: agent '{cfg.agent}' needs a multiple of "
            f"{SPATIAL_COMPRESS} (its encoders downsample by {SPATIAL_COMPRESS}); "
            f"e.g. {' or '.join(map(str, near))}"
        )
    channel = VARIANTS.get(spec.name, {}).get(variant, {}).get("mode") == "channel"
    stackable = spec.name in FRAME_STACKS and channel and cfg.trainer in ("bc", "dagger")
    if cfg.policy.frame_stack > 1 and not stackable:
        raise UsageError(
            f"--set policy.frame_stack={cfg.policy.frame_stack}: a frame stack is built for agent "
            f"{' and '.join(FRAME_STACKS)} in channel mode with trainer bc or dagger, "
            f"not agent '{cfg.agent}' with trainer '{cfg.trainer}'"
        )
    navigation = TASKS.get(cfg.task).renderer == "egl"  # MiniWorld: the geodesic oracle
    if cfg.il.expert != "geodesic" and not (navigation and cfg.trainer in ("bc", "dagger")):
        raise UsageError(
            f"--set il.expert={cfg.il.expert}: another expert is built for the navigation "
            "tasks' imitation trainers bc and dagger, not task "
            f"'{cfg.task}' with trainer '{cfg.trainer}' (valid there: geodesic)"
        )
    if cfg.trainer == "ddppo" and cfg.ppo.sync_frac < 1 and cfg.ppo.num_steps < 4:
        raise UsageError(
            f"--set ppo.num_steps={cfg.ppo.num_steps}: DD-PPO preempts a straggler's rollout "
            "after a quarter of it (ppo.sync_frac < 1), which needs ppo.num_steps >= 4; "
            "raise it or set ppo.sync_frac=1"
        )
    if cfg.trainer in RL_TRAINERS and cfg.ppo.num_envs < cfg.ppo.num_mini_batch:
        raise UsageError(
            f"--set ppo.num_mini_batch={cfg.ppo.num_mini_batch}: PPO splits "
            f"ppo.num_envs={cfg.ppo.num_envs} environments into minibatches, so "
            "it must be <= ppo.num_envs"
        )


def check_device(value: str) -> None:
    """``auto``, ``cpu``, or a CUDA device this machine has (one line otherwise)."""
    if value == "auto":
        return
    import torch

    valid = "auto, cpu, cuda, cuda:N"
    try:
        device = torch.device(value)
    except (RuntimeError, ValueError):
        raise UsageError(f"--set device={value}: not a device; valid: {valid}") from None
    if device.type not in DEVICE_TYPES:
        raise UsageError(f"--set device={value}: the suite runs on {valid}, not '{device.type}'")
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise UsageError(
                f"--set device={value}: this machine has no CUDA device (torch "
                f"{torch.__version__}); use auto or cpu"
            )
        if device.index is not None and device.index >= count:
            raise UsageError(
                f"--set device={value}: this machine has {count} CUDA "
                f"device(s), cuda:0 to cuda:{count - 1}"
            )


def check_flags(args: argparse.Namespace) -> None:
    """Flags that exclude each other, and flag values argparse lets through."""
    given = [f for f in ("resume", "overwrite", "skip_recorded") if getattr(args, f, False)]
    if len(given) > 1:
        flags = " and ".join("--" + f.replace("_", "-") for f in given)
        raise UsageError(
            f"{flags} exclude each other (--skip-recorded resumes an unfinished "
            "run and keeps a recorded one; --overwrite replaces it)"
        )
    if args.trainer is not None and not args.trainer.strip():
        raise UsageError(
            "--trainer is empty; leave it out for the profile's trainer, or name "
            "one (see 'benchmark list')"
        )


def resolve_config(args: argparse.Namespace) -> config_mod.RunConfig:
    """Check every name and override in ``args``; return the resolved config."""
    check_flags(args)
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
    cfg = config_mod.apply_overrides(cfg, profile.resolved(task.name, trainer))
    cfg = config_mod.apply_overrides(cfg, parse_set_args(args.overrides))
    check_values(cfg, task)
    return cfg


def add_identity_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments that name a run (what :func:`resolve_config` reads): task, agent,
    trainer, profile, seed and ``--set``; ``benchmark run`` and ``benchmark config``."""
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
