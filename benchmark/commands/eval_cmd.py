"""``benchmark eval``: evaluate a trained run on another task or split, without retraining.

The paper trains on ImageNav and evaluates the same agents on other datasets (Table 2),
under perturbed goal cameras (Table 8) and on instance ImageNav (Table 9). This command
does that for a recorded run: it loads the run's checkpoint, checks that the target
task gives the observation and action spaces the policy was trained on (a reference
agent's run, which has no checkpoint, is rebuilt from its factory), evaluates it
under the run's own evaluation settings (``--set eval.*`` may change them), and records
the result in ``results/evals/<run>__on__<task>__<splits>/``: ``config.json`` (the
evaluation's config), ``source.json`` (the training run, its commit and the checkpoint's
SHA-256), ``episodes.parquet`` and ``summary.json``. ``benchmark tables`` reads these
records beside the runs (``benchmark/report/tables.py``).
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from pathlib import Path
from typing import Any

from benchmark.core import config as config_mod
from benchmark.core import graphics, records
from benchmark.core.errors import UsageError
from benchmark.core.registry import AGENTS, PROFILES, TASKS, load_builtins, resolve_agent
from benchmark.core.values import parse_set_args
from benchmark.eval_records import (
    checkpoint_sha256,
    covered,
    own_overrides,
    read_json,
    record_name,
    source_run,
    stored_config,
)
from benchmark.validation import check_values

NAME = "eval"
HELP = "evaluate a trained run on another task or split without retraining (results/evals/)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--run", help="a finished run: its directory or its id under results/runs/")
    source.add_argument(
        "--model",
        help="a model folder (results/models/RUN, `benchmark export`): evaluated "
        "without its run directory, recorded under results/model_evals/",
    )
    parser.add_argument(
        "--task", default=None, help="the task to evaluate on (default: the run's own)"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="eval.KEY=VALUE",
        help="change an evaluation setting, e.g. --set eval.splits=houses-large/val",
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace this evaluation's record (moved to results/evals/.replaced/)",
    )
    parser.add_argument(
        "--skip-recorded",
        action="store_true",
        help="if this evaluation is already recorded, print it and stop (an unfinished one "
        "is redone: an evaluation has nothing to resume)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def _replacing(run) -> str:
    return f" (replaces {run.home} once finished)" if run.home else ""


def eval_config(src: config_mod.RunConfig, task: str, overrides: list[str]) -> config_mod.RunConfig:
    """The evaluation's config: the training run's identity and settings on ``task`` (its
    ``env`` keys that the target task's section has; the rest are the section's defaults
    under the run's profile), then the target task's own ``eval.*`` settings under that
    profile (``ProfileSpec.task_overrides``), then the ``eval.*`` overrides. The device is
    this machine's choice (``auto`` unless ``--set device=...``), not the training run's."""

    sets = parse_set_args(overrides)
    bad = [k for k in sets if not k.startswith("eval.") and k != "device"]
    if bad:
        raise UsageError(
            f"--set {bad[0]}: benchmark eval changes eval.* settings (and the "
            "device) only; the policy was trained under the others"
        )
    cfg = config_mod.RunConfig(
        task=task, agent=src.agent, trainer=src.trainer, profile=src.profile, seed=src.seed
    )
    profile_env = {
        k: v for k, v in PROFILES.get(src.profile).resolved(task).items() if k.startswith("env.")
    }
    keys = config_mod.settable_keys(cfg)
    trained = {
        k: v
        for k, v in config_mod.flatten(config_mod.to_dict(src)).items()
        if k in keys and k != "device"
    }
    # The target task's own evaluation settings under the profile, if it has any (mini's
    # instance-imagenav: houses/val only, its houses need several rooms), come next.
    own = (
        {}
        if task == src.task
        else {
            k: v
            for k, v in PROFILES.get(src.profile).task_overrides.get(task, {}).items()
            if k.startswith("eval.")
        }
    )
    cfg = config_mod.apply_overrides(cfg, {**profile_env, **trained, **own})
    return config_mod.apply_overrides(cfg, sets)


def _source(path: Path, src: config_mod.RunConfig, trainable: bool) -> dict:
    meta = read_json(path / "meta.json") if (path / "meta.json").exists() else {}
    sessions = meta.get("sessions") or [{}]  # "started": what runs.source_started reads
    return {
        "run": path.name,
        "task": src.task,
        "started": meta.get("started"),
        "commit": sessions[-1].get("commit") if isinstance(sessions[-1], dict) else None,
        "checkpoint_sha256": checkpoint_sha256(path / "checkpoint.pt") if trainable else None,
    }


def _current(existing: Any, cfg: config_mod.RunConfig, source: dict) -> str | None:
    """Why a finished record cannot stand for this evaluation (None: it can)."""
    try:
        old = read_json(existing.path / "source.json")
        stored = config_mod.stored_flat(read_json(existing.path / "config.json"))
    except UsageError as err:
        return str(err)
    if (
        old.get("started") != source["started"]
        or old.get("checkpoint_sha256") != source["checkpoint_sha256"]
    ):
        return "its run was retrained since"
    now = config_mod.flatten(json.loads(json.dumps(config_mod.to_dict(cfg))))
    diff = sorted(
        k for k in set(stored) | set(now) if k != "eval.workers" and stored.get(k) != now.get(k)
    )
    return f"it was recorded with other settings ({', '.join(diff)})" if diff else None


def main(args: argparse.Namespace) -> int:
    load_builtins()
    if args.model:
        return evaluate_model(args)
    path = source_run(args.run)
    src = stored_config(path)
    spec, _ = resolve_agent(src.agent)
    target = args.task or src.task
    task = TASKS.get(target)
    from baselines import checkpoint as ckpt
    from benchmark import evaluation, reporting
    from benchmark.core.runs import Run, results_root

    cfg = eval_config(src, task.name, args.overrides)
    check_values(cfg, task, training=False)
    splits = evaluation.eval_splits(cfg, task)
    evals = results_root() / "evals"
    own = own_overrides(cfg, args.overrides, eval_config(src, task.name, []))
    name = record_name(path.name, cfg, splits, own)
    done = covered(path, task.name, src.task, evals, name, own)
    again = [f"{d}/{s}" for d, s in splits if f"{d}/{s}" in done]
    if again:
        raise UsageError(
            f"run {path.name} already has {task.name} episodes on "
            f"{', '.join(again)} (its own record or another evaluation record); "
            "pick other splits with --set eval.splits=..."
        )
    ckpt_path = path / "checkpoint.pt"
    if spec.trainable:
        if not ckpt_path.exists():
            raise UsageError(
                f"run {path.name} has no checkpoint.pt (checkpoints are not "
                "committed): train it here first with 'benchmark run ... "
                "--overwrite'"
            )
        try:
            payload = ckpt.load(ckpt_path, expect=config_mod.to_dict(src))
        except UsageError as err:
            raise UsageError(f"cannot evaluate run {path.name}: {err}") from None
    graphics.require(task.renderer)
    TASKS.load(task.name)
    if spec.trainable:
        evaluation.check_spaces(cfg, task, payload["spaces"], source=path.name)
    source = _source(path, src, spec.trainable)
    from benchmark.core.runs import provenance

    changed = {**provenance(path).overrides, **own}  # the run's overrides, then its own
    existing = Run(evals / name, cfg)
    overwrite = args.overwrite
    if args.skip_recorded and existing.finished:
        records.read_summary(existing.path)  # a record that does not read back: one line
        why = _current(existing, cfg, source)
        if why is None:
            print(f"evaluation {name} already recorded; not rerun")
            print(reporting.summary_table(existing))
            return 0
        print(f"evaluation {name} is redone: {why}")
    if args.skip_recorded and existing.path.exists():
        overwrite = True  # unfinished (nothing to resume) or no longer current
    run = Run.open(cfg, overwrite=overwrite, root=evals, name=name)
    print(f"eval {path.name} on {task.name} -> {run.path}{_replacing(run)}")
    try:
        _evaluate(run, cfg, task, spec, ckpt_path, source, changed, progress=not args.no_progress)
    except BaseException as err:
        run.abandon(quiet=isinstance(err, UsageError))
        raise
    print(reporting.summary_table(run))
    return 0


def _evaluate(
    run, cfg, task, spec, ckpt_path: Path, source: dict, changed: dict, *, progress: bool
) -> None:
    from benchmark import evaluation, reporting

    run.write_json("source.json", source)
    if spec.trainable:
        from baselines.policy_agent import decoding, load_agent

        make_agent = functools.partial(load_agent, str(ckpt_path), seed=cfg.seed, **decoding(cfg))
    else:  # a reference agent (random, blind, oracle) has no checkpoint: its factory
        make_agent = functools.partial(AGENTS.load(spec.name), seed=cfg.seed)
    controls = cfg.eval.controls if spec.trainable else ()  # as benchmark run: learned only
    start = time.perf_counter()
    episodes = evaluation.evaluate_with_controls(
        cfg, task, make_agent, controls=controls, progress=progress
    )
    reporting.record_evaluation(
        run,
        episodes,
        wall_seconds=time.perf_counter() - start,
        extra={"source": source, "overrides": changed},
    )


def evaluate_model(args: argparse.Namespace) -> int:
    """``eval --model DIR``: a model folder on its run's task (or ``--task``) under its run's
    evaluation settings and ``--set eval.*``, recorded in ``results/model_evals/``; its
    episodes are compared with the run's recorded ones where that record is here."""
    from baselines.models import read_config, spaces_from_json
    from benchmark import evaluation, replay, reporting
    from benchmark.core.runs import Run, results_root

    model = Path(args.model)
    config = read_config(model)
    src = replay.model_config(model)
    task = TASKS.get(args.task or src.task)
    cfg = eval_config(src, task.name, args.overrides)
    check_values(cfg, task, training=False)
    graphics.require(task.renderer)
    TASKS.load(task.name)
    evaluation.check_spaces(cfg, task, spaces_from_json(config["spaces"]), source=model.name)
    own = own_overrides(cfg, args.overrides, eval_config(src, task.name, []))
    name = record_name(model.name, cfg, evaluation.eval_splits(cfg, task), own)
    run = Run.open(cfg, overwrite=args.overwrite, root=results_root() / "model_evals", name=name)
    print(f"eval model {model} on {task.name} -> {run.path}{_replacing(run)}")
    start = time.perf_counter()
    try:
        episodes = replay.evaluate(
            model, cfg, controls=cfg.eval.controls, progress=not args.no_progress
        )
        source = {"model": str(model), **config.get("source", {})}
        reporting.record_evaluation(
            run,
            episodes,
            wall_seconds=time.perf_counter() - start,
            extra={"source": source, "overrides": own},
        )
    except BaseException as err:
        run.abandon(quiet=isinstance(err, UsageError))
        raise
    print(reporting.summary_table(run))
    run_name = str(config.get("source", {}).get("run", ""))
    recorded = results_root() / "runs" / run_name / "episodes.parquet"
    if task.name == src.task and recorded.exists():
        import pandas as pd

        match = replay.compare(episodes, pd.read_parquet(recorded), task.name)
        other = f"; other outcomes: {', '.join(match.differing[:5])}" if match.differing else ""
        print(
            f"of {match.compared} episodes, {match.same_outcome} with the outcome the run "
            f"{recorded.parent.name} recorded and {match.identical} identical in every "
            f"column{other}"
        )
    return 0
