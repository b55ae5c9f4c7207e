"""The commands that fill a table's rows: the runs and evaluations behind each row, which of
them are recorded, and which evaluations a profile runs (what ``benchmark sweep`` plans)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from benchmark.core.config import RunConfig
from benchmark.core.registry import PROFILES, TASKS, load_builtins, resolve_agent
from benchmark.core.runs import (
    results_root,
)
from benchmark.report.model import Row, TableDef, profile_trainer


def row_commands(table: TableDef, row: Row, profile: str | None) -> list[tuple[str, ...]]:
    """The ``benchmark`` commands (argv after ``python -m benchmark``) that fill ``row``
    under ``profile``, in order: ``run`` of the agent on the task it is trained on, then,
    for a row evaluated elsewhere (``Row.trained_on``, or a table of settings' splits that
    the run's own evaluation does not cover), ``eval`` of that run on what is missing (one
    per column group of a table of settings: a group added later is one more record). A
    control row comes with its agent's run (the same commands); a row of another method
    (no agent) needs none."""
    if not row.agent:
        return []

    load_builtins()
    spec, variant = resolve_agent(row.agent)
    agent = spec.name if variant == "default" else f"{spec.name}:{variant}"
    prof = table.run_profile(profile) or "paper"
    source = row.trained_on or row.task
    run = ("run", "--task", source, "--agent", agent, "--profile", prof)
    own = () if row.trained_on else evaluated_splits(prof, source)
    missing = [split for split in row.splits(table, profile) if split not in own]
    if not missing:  # the run's own evaluation covers the row's splits
        return [run]
    evaluate = ("eval", "--run", _profile_run_id(source, agent, prof))
    if row.trained_on:
        evaluate += ("--task", row.task)
    if table.settings:  # one evaluation record per column group (a group can come later)
        return [run, *((*evaluate, "--set", f"eval.splits={split}") for split in missing)]
    if not row.trained_on:  # the run's own task on splits it did not evaluate (split B, ...)
        evaluate += ("--set", "eval.splits=" + ",".join(missing))
    return [run, evaluate]


def table_commands(tables: tuple[TableDef, ...], profile: str | None) -> list[tuple[str, ...]]:
    """Every command behind ``tables`` once: all runs first, then the evaluations of them."""
    cmds = dict.fromkeys(c for t in tables for r in t.rows for c in row_commands(t, r, profile))
    return sorted(cmds, key=lambda c: c[0] == "eval")  # stable: runs, then evals


def fill_commands(
    table: TableDef, frame: pd.DataFrame, profile: str | None, root: Path | None = None
) -> list:
    """``(row label, command)`` for each of our rows with a ``not run`` cell: the record it
    reads (:func:`row_commands`' last), after the run it evaluates when that is missing."""
    runs = (root or results_root()) / "runs"
    out = []
    for row, (_, cells) in zip(table.rows, frame.iterrows(), strict=True):
        cmds = row_commands(table, row, profile)
        if row.control or not cmds or not (cells == "not run").any():
            continue
        if len(cmds) == 1 and _recorded(runs, cmds[0], profile):
            # recorded, but left out (a dirty tree, --set overrides): only a rerun fills it
            cmds = [(*cmds[0], "--overwrite")]
        if len(cmds) > 1 and (runs / cmds[-1][2] / "summary.json").exists():
            run_dir, retrain = runs / cmds[-1][2], (*cmds[0], "--overwrite")
            cmds = _missing_evaluations(table, row, cells, cmds[1:], profile)
            if not cmds:  # only a rerun of the run fills the groups left
                cmds = [retrain]
            elif (
                (run_dir / "config.json").exists()
                and not (run_dir / "checkpoint.pt").exists()
                and "__none__" not in run_dir.name
            ):
                # its checkpoint is not here (checkpoints are not committed): retrain first
                cmds = [retrain, *cmds]
        out.append((row.label, " && ".join(_shell(c) for c in cmds)))
    return out


def _shell(cmd: tuple[str, ...]) -> str:
    """A command as a user types it: a DD-PPO run (the paper profiles' navigation trainer)
    under torchrun, one rank per GPU (the paper: 8)."""
    args = dict(zip(cmd[1::2], cmd[2::2], strict=False))
    if cmd[0] == "run" and "--trainer" not in args:
        spec, _ = resolve_agent(args["--agent"])
        trainer = profile_trainer(args.get("--profile", "paper"), args["--task"])
        if spec.trainable and trainer == "ddppo":
            return "torchrun --standalone --nproc_per_node=8 -m benchmark " + " ".join(cmd)
    return "python -m benchmark " + " ".join(cmd)


def _profile_run_id(task: str, agent: str, profile: str) -> str:
    """The id of the run ``benchmark run --task T --agent A --profile P`` records (seed 0,
    the profile's trainer, no overrides)."""
    from benchmark.core.runs import profile_config, run_id

    spec, _ = resolve_agent(agent)
    trainer = (profile_trainer(profile, task) or "none") if spec.trainable else "none"
    cfg = RunConfig(task=task, agent=agent, trainer=trainer, profile=profile)
    return run_id(profile_config(cfg))


def _recorded(runs: Path, cmd: tuple[str, ...], profile: str | None) -> bool:
    """Whether the run that ``benchmark run`` argv ``cmd`` makes has a finished record."""
    args = dict(zip(cmd[1::2], cmd[2::2], strict=False))
    run = _profile_run_id(args["--task"], args["--agent"], profile or "paper")
    return (runs / run / "summary.json").exists()


def _missing_evaluations(
    table: TableDef, row: Row, cells: pd.Series, evaluations: list, profile: str | None
) -> list:
    """The run is recorded: the evaluations still missing. One for a table of one group;
    in a table of column groups, one per group whose cells read ``not run``."""
    if not table.settings:
        return evaluations[-1:]
    wanted = {
        f"eval.splits={row.reads(splits)[0]}"
        for setting, splits in table.groups(profile)
        if any(cells.get(f"{m} {setting} (ours)") == "not run" for m, _ in table.metrics)
    }
    # none: the groups left are ones the run's own evaluation should cover (it was recorded
    # with other eval.splits), which only a rerun of it fills
    return [c for c in evaluations if c[-1] in wanted]


def evaluated_splits(profile: str, task: str, target: str | None = None) -> tuple[str, ...]:
    """The 'dataset/split's a run of ``task`` under ``profile`` evaluates on ``target``
    (default: ``task``): the profile's ``eval.splits`` for ``target`` itself when it has
    its own (mini's instance-imagenav), else those for ``task`` (which carry over to
    ``benchmark eval``), else ``target``'s own evaluation splits."""

    load_builtins()
    target = target or task
    if profile not in PROFILES.names() or target not in TASKS.names():
        return ()
    spec = PROFILES.get(profile)
    own = spec.task_overrides.get(target, {}).get("eval.splits") if target != task else None
    splits = own or spec.resolved(task).get("eval.splits")  # as benchmark eval's eval_config
    return tuple(splits) if splits else tuple(f"{d}/{s}" for d, s in TASKS.get(target).eval_splits)
