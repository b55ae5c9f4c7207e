"""The sweep behind the tables: which commands, which are recorded, how long the rest take.

``plan(tables, profile, seeds)`` lists every ``benchmark run`` behind the rows of the
tables (one per task x agent x seed; a control row is evaluated by its agent's run) and
then every ``benchmark eval`` of those runs on the tasks/splits that their own evaluation
does not cover (``benchmark/report/tables.py``, :func:`~benchmark.tables.row_commands`). Each
step knows its record, so a recorded one is skipped and the estimate of the rest comes
from the wall times of the recorded steps of the same kind (same task, agent and
profile). ``benchmark sweep`` (and ``nox -s ablations``) runs the plan one step after the
other in child processes: a step that fails is reported and the sweep goes on; the exit
code is 1 if any failed.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from benchmark.core import config as config_mod
from benchmark.core import records
from benchmark.core.errors import UsageError
from benchmark.core.registry import default_trainer, resolve_agent
from benchmark.core.runs import provenance, results_root
from benchmark.eval_records import covered, record_name


@dataclass(frozen=True)
class Step:
    argv: tuple[str, ...]
    """After ``python -m benchmark``."""
    record: Path
    """The record (run or evaluation directory) the step writes; ``summary.json`` in it
    marks it done."""
    kind: str
    """Steps of one kind take about as long: ``run task agent`` or ``eval agent task ...``."""
    family: str
    """A coarser kind for an estimate when no step of the kind is recorded: ``run task``
    (another agent's time) or ``eval task``."""
    splits: tuple[str, ...] = ()
    """An evaluation's 'dataset/split's (its task is ``kind``'s third word)."""

    @property
    def recorded(self) -> bool:
        """The record is finished, and (an evaluation) its run was not retrained since; or
        (an evaluation) other records of its run already hold all its splits, as when an
        earlier command evaluated several splits at once (``benchmark eval`` refuses to
        repeat them)."""
        if not (self.record / "summary.json").exists():
            return self.argv[0] == "eval" and self._covered()
        if self.unreadable:
            return False
        if provenance(self.record).overrides:  # made with --set under this plain id
            return False
        if self.argv[0] != "eval":
            return True
        from benchmark.report.loading import stale_reason

        try:
            source = json.loads((self.record / "source.json").read_text())
        except (OSError, ValueError):
            return False
        runs = self.record.parent.parent / "runs"
        return isinstance(source, dict) and stale_reason(source, runs) is None

    @property
    def unreadable(self) -> str:
        """Why the record's ``summary.json`` does not read back ("" when it does)."""
        try:
            records.read_summary(self.record)
        except records.RecordError as err:
            return err.why
        return ""

    def _covered(self) -> bool:
        run = self.argv[self.argv.index("--run") + 1]
        path = self.record.parent.parent / "runs" / run
        if not path.is_dir() or not self.splits:
            return False
        task = self.kind.split(" ")[2]
        have = covered(path, task, run.split("__")[0], self.record.parent, self.record.name)
        return set(self.splits) <= have

    def command(self) -> str:
        return "python -m benchmark " + " ".join(self.argv)


def _with_seed(cmd: tuple[str, ...], seed: int) -> tuple[str, ...]:
    if cmd[0] == "run":
        return (*cmd, "--seed", str(seed)) if seed else cmd
    run_id = cmd[2].replace("__seed0", f"__seed{seed}")
    return (cmd[0], cmd[1], run_id, *cmd[3:])


def _step(cmd: tuple[str, ...], profile: str, root: Path) -> Step:
    from benchmark.core.runs import profile_config, run_id
    from benchmark.report.fill import evaluated_splits

    args = dict(zip(cmd[1::2], cmd[2::2], strict=False))
    if cmd[0] == "run":
        spec, _ = resolve_agent(args["--agent"])
        trainer = default_trainer(profile, args["--task"]) if spec.trainable else "none"
        cfg = config_mod.RunConfig(
            task=args["--task"],
            agent=args["--agent"],
            trainer=trainer,
            profile=profile,
            seed=int(args.get("--seed", 0)),
        )
        pool = "learned" if spec.trainable else "reference"  # blind takes seconds, EF minutes
        return Step(
            cmd,
            root / "runs" / run_id(profile_config(cfg)),
            f"run {args['--task']} {args['--agent']}",
            f"run {args['--task']} {pool}",
        )
    source = args["--run"]
    src_task = source.split("__")[0]
    task = args.get("--task", src_task)
    sets = args.get("--set", "")
    splits = (
        sets.partition("=")[2].split(",")
        if sets.startswith("eval.splits=")
        else list(evaluated_splits(profile, src_task, task))
    )
    cfg = config_mod.RunConfig(task=task, agent="random", trainer="none", profile=profile)
    name = record_name(source, cfg, [tuple(s.split("/", 1)) for s in splits])
    kind = f"eval {source.split('__')[1]} {task} {','.join(splits)}"
    return Step(cmd, root / "evals" / name, kind, f"eval {task} {','.join(splits)}", tuple(splits))


def plan(tables, profile: str, seeds: tuple[int, ...] = (0,), root: Path | None = None) -> list:
    """The sweep's steps in order: every run (each seed), then every evaluation."""
    from benchmark.report.fill import table_commands

    root = root or results_root()
    cmds = table_commands(tables, profile)
    steps = [_step(_with_seed(c, s), profile, root) for c in cmds if c[0] == "run" for s in seeds]
    steps += [_step(_with_seed(c, s), profile, root) for c in cmds if c[0] == "eval" for s in seeds]
    return steps


def _wall(step: Step) -> float | None:
    try:
        return float(records.read_summary(step.record)["wall_seconds"])
    except records.RecordError:
        return None


def estimate(steps: list[Step]) -> tuple[float, int]:
    """Seconds the unrecorded steps should take (from the recorded steps of the same kind)
    and how many of them have no such measurement."""
    walls: dict[str, list[float]] = {}
    for step in steps:
        wall = _wall(step) if step.recorded else None
        if wall is not None:
            walls.setdefault(step.kind, []).append(wall)
            walls.setdefault(step.family, []).append(wall)
    total, unknown = 0.0, 0
    for step in steps:
        if step.recorded:
            continue
        known = walls.get(step.kind) or walls.get(step.family)
        if known:
            total += sum(known) / len(known)
        else:
            unknown += 1
    return total, unknown


def describe(steps: list[Step]) -> str:
    done = sum(s.recorded for s in steps)
    seconds, unknown = estimate(steps)
    lines = [
        f"sweep: {len(steps)} steps ({sum(s.argv[0] == 'run' for s in steps)} runs, "
        f"{sum(s.argv[0] == 'eval' for s in steps)} evaluations), {done} recorded, "
        f"{len(steps) - done} to do; estimated {seconds / 60:.0f} min for "
        f"{len(steps) - done - unknown} of them"
        + (f" ({unknown} never measured here)" if unknown else "")
    ]
    lines += [
        f"  {'recorded' if s.recorded else 'to do   '}  {s.command()}{_why(s)}" for s in steps
    ]
    return "\n".join(lines)


def _why(step: Step) -> str:
    """Why a finished record at the step's name does not count (else "")."""
    if step.recorded or not (step.record / "summary.json").exists():
        return ""
    if step.unreadable:
        return (
            f"  (its summary.json is unreadable: {step.unreadable}; the step stops on it: "
            "repair it, or run the step with --overwrite)"
        )
    changed = provenance(step.record).overrides
    if changed:
        sets = ", ".join(f"{k}={v}" for k, v in changed.items())
        return f"  (its record was made with --set {sets}: not the profile's run)"
    return ""


def run(steps: list[Step], flag: str, echo=print) -> int:
    """Run the steps not yet recorded, each in a child process; report failures and go
    on. Returns the number of failed steps."""
    failed = []
    todo = [s for s in steps if not s.recorded or flag == "--overwrite"]
    for k, step in enumerate(todo, 1):
        echo(f"[{k}/{len(todo)}] {step.command()} {flag}")
        start = time.perf_counter()
        code = subprocess.call([sys.executable, "-m", "benchmark", *step.argv, flag])
        took = time.perf_counter() - start
        if code != 0:
            failed.append((step, code))
            echo(f"[{k}/{len(todo)}] failed (exit {code}) after {took:.0f} s; going on")
        else:
            echo(f"[{k}/{len(todo)}] done in {took:.0f} s")
    for step, code in failed:
        echo(f"failed (exit {code}): {step.command()}")
    return len(failed)


def run_step(argv: list[str]) -> int:
    """One step as a job (submitit pickles this): ``python -m benchmark ARGV``."""
    return subprocess.call([sys.executable, "-m", "benchmark", *argv])


def submit(
    steps: list[Step],
    flag: str,
    *,
    cluster: str,
    folder: Path,
    timeout_min: int,
    gpus: int,
    cpus: int,
    partition: str | None,
    echo=print,
) -> int:
    """Submit the unrecorded steps through submitit as two job arrays, runs then
    evaluations (on SLURM the second waits for the first: ``--dependency=afterany``; on
    submitit's local executor, for testing, this waits for the runs). Returns the number of
    failed jobs where it waited for them (local), else 0."""
    try:
        import submitit
    except ImportError:
        raise UsageError("--launcher needs submitit: pip install submitit") from None
    todo = [s for s in steps if not s.recorded or flag == "--overwrite"]
    extra = [flag] if flag else []
    runs = [[*s.argv, *extra] for s in todo if s.argv[0] == "run"]
    evals = [[*s.argv, *extra] for s in todo if s.argv[0] == "eval"]
    try:
        executor = submitit.AutoExecutor(folder=str(folder), cluster=cluster)
    except RuntimeError as err:  # e.g. 'Could not detect "srun"': not a SLURM node
        raise UsageError(f"submission to {cluster} failed: {err}") from None
    executor.update_parameters(
        timeout_min=timeout_min,
        gpus_per_node=gpus,
        cpus_per_task=cpus,
        nodes=1,
        tasks_per_node=1,
        name="fgbench-sweep",
    )
    if partition:
        executor.update_parameters(slurm_partition=partition)
    failed, jobs = 0, []
    if runs:
        jobs = _map(executor, runs, cluster)
        echo(
            f"submitted {len(jobs)} runs as job array {jobs[0].job_id.split('_')[0]} "
            f"(logs in {folder})"
        )
    if evals:
        if jobs and cluster == "slurm":
            executor.update_parameters(
                slurm_additional_parameters={
                    "dependency": f"afterany:{jobs[0].job_id.split('_')[0]}"
                }
            )
        elif jobs:
            failed += _failures(jobs)
            jobs = []
        more = _map(executor, evals, cluster)
        echo(
            f"submitted {len(more)} evaluations as job array {more[0].job_id.split('_')[0]}"
            + (" (after the runs)" if cluster == "slurm" and runs else "")
        )
        jobs += more
    if cluster != "slurm":
        failed += _failures(jobs)
    return failed


def _map(executor, argvs: list[list[str]], cluster: str) -> list:

    try:
        return executor.map_array(run_step, argvs)
    except FileNotFoundError as err:  # no sbatch here
        raise UsageError(
            f"cannot submit to {cluster}: {err.filename or err} not found; "
            "--launcher slurm runs on a SLURM login node"
        ) from None
    except Exception as err:  # noqa: BLE001 - submitit's FailedJobError, sbatch's refusals
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise UsageError(f"submission to {cluster} failed: {first}") from None


def _failures(jobs: list) -> int:
    """Jobs that exited non-zero, crashed or timed out (waited for)."""
    failed = 0
    for job in jobs:
        try:
            failed += job.result() != 0
        except Exception:  # noqa: BLE001 - a crashed or timed-out job is a failed step
            failed += 1
    return failed
