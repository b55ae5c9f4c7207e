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
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from benchmark.core import config as config_mod
from benchmark.core import records
from benchmark.core.errors import UsageError
from benchmark.core.fields import RL_TRAINERS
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
    trainer: str = ""
    """A run's trainer (``ddppo`` runs start one rank per GPU; ``benchmark/launch.py``)."""
    steps: int = 0
    """A learned run's environment steps (``train.total_steps``; 0 for imitation and
    evaluations), for the GPU-hour estimate."""

    @property
    def distributed(self) -> bool:
        return self.trainer == "ddppo"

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
    profile = args.get("--profile", profile)  # a table's budget profile (paper-ablation)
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
        resolved = profile_config(cfg)
        rl = trainer in RL_TRAINERS
        return Step(
            cmd,
            root / "runs" / run_id(resolved),
            f"run {args['--task']} {args['--agent']}",
            f"run {args['--task']} {pool}",
            trainer=trainer,
            steps=int(resolved.train.total_steps) if rl else 0,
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


def gpu_rate(root: Path) -> tuple[float, str] | None:
    """A per-GPU PPO rate (env steps/s) that ``benchmark speed`` recorded on a CUDA device,
    with where it comes from; None when no GPU has been measured."""
    import pandas as pd

    for path in sorted((root / "speed").glob("*.csv")):
        try:
            frame = pd.read_csv(path)
        except (OSError, ValueError):
            continue
        if not {"name", "rate", "note"} <= set(frame.columns):
            continue
        rows = frame[
            frame["name"].astype(str).str.fullmatch(r"ppo ef")
            & frame["note"].astype(str).str.contains("cuda")
        ]
        if len(rows):
            return float(rows["rate"].iloc[0]), f"{path.name}: {rows['note'].iloc[0]}"
    return None


def _steps(n: int) -> str:
    return f"{n / 1e9:.3g}B" if n >= 1e9 else f"{n / 1e6:.3g}M" if n >= 1e6 else str(n)


def gpu_hours(steps: list[Step], root: Path) -> str:
    """The labelled GPU-hour line of a plan's reinforcement-learning runs ("" if none)."""
    todo = [s for s in steps if s.steps and not s.recorded]
    if not todo:
        return ""
    total = sum(s.steps for s in todo)
    counts = Counter(s.steps for s in todo)
    mix = " + ".join(f"{n} x {_steps(k)}" for k, n in sorted(counts.items(), reverse=True))
    head = (
        f"GPU time: {len(todo)} PPO/DD-PPO runs to do ({mix} environment steps = {_steps(total)}); "
    )
    rate = gpu_rate(root)
    if rate is None:
        return head + (
            "no estimate: no per-GPU rate is recorded (the paper reports 8 x RTX 3090 and "
            "500M steps per main run but no training time; `python -m benchmark speed --only "
            "ppo` on a GPU machine records one in results/speed/)"
        )
    per_gpu, source = rate
    return head + (
        f"estimated {total / per_gpu / 3600:,.0f} GPU-hours at {per_gpu:.0f} steps/s per GPU "
        f"(an estimate from {source}; DD-PPO's scaling across GPUs not included)"
    )


def describe(steps: list[Step]) -> str:
    done = sum(s.recorded for s in steps)
    seconds, unknown = estimate(steps)
    lines = [
        f"sweep: {len(steps)} steps ({sum(s.argv[0] == 'run' for s in steps)} runs, "
        f"{sum(s.argv[0] == 'eval' for s in steps)} evaluations), {done} recorded, "
        f"{len(steps) - done} to do; estimated {seconds / 60:.0f} min for "
        f"{len(steps) - done - unknown} of them (from the recorded steps' wall times here)"
        + (f" ({unknown} never measured here)" if unknown else "")
    ]
    gpu = gpu_hours(steps, steps[0].record.parent.parent) if steps else ""
    lines += [gpu] if gpu else []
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


def local_ranks() -> int:
    """DD-PPO ranks of a local sweep: one per CUDA device, else one (gloo on the CPU)."""
    import torch

    return max(1, torch.cuda.device_count())


def run(steps: list[Step], flag: str, echo=print) -> int:
    """Run the steps not yet recorded, each in a child process (a DD-PPO run under torchrun,
    :func:`local_ranks` ranks); report failures and go on. Returns the number of failed
    steps."""
    from benchmark.launch import torchrun

    failed = []
    todo = [s for s in steps if not s.recorded or flag == "--overwrite"]
    for k, step in enumerate(todo, 1):
        echo(f"[{k}/{len(todo)}] {step.command()} {flag}")
        start = time.perf_counter()
        argv = [*step.argv, flag]
        cmd = (
            torchrun(argv, local_ranks())
            if step.distributed
            else [sys.executable, "-m", "benchmark", *argv]
        )
        code = subprocess.call(cmd)
        took = time.perf_counter() - start
        if code != 0:
            failed.append((step, code))
            echo(f"[{k}/{len(todo)}] failed (exit {code}) after {took:.0f} s; going on")
        else:
            echo(f"[{k}/{len(todo)}] done in {took:.0f} s")
    for step, code in failed:
        echo(f"failed (exit {code}): {step.command()}")
    return len(failed)


def _arrays(steps: list[Step], flag: str) -> list[tuple[str, bool, list[list[str]]]]:
    """The job arrays a submission makes, in order: (what, distributed, argvs): DD-PPO
    runs, other runs, then evaluations (which wait for the runs)."""
    todo = [s for s in steps if not s.recorded or flag == "--overwrite"]
    extra = [flag] if flag else []
    groups = (
        ("DD-PPO runs", True, [s for s in todo if s.argv[0] == "run" and s.distributed]),
        ("runs", False, [s for s in todo if s.argv[0] == "run" and not s.distributed]),
        ("evaluations", False, [s for s in todo if s.argv[0] == "eval"]),
    )
    return [
        (what, dist, [[*s.argv, *extra] for s in group]) for what, dist, group in groups if group
    ]


def describe_jobs(steps: list[Step], flag: str, slurm) -> str:
    """What ``--launcher slurm`` would submit (``sweep --dry-run --launcher slurm``)."""
    lines = ["slurm: job arrays through submitit (sbatch; srun starts each task)"]
    for what, dist, argvs in _arrays(steps, flag):
        p = slurm.parameters(dist)
        sbatch = ", ".join(f"{k}={v}" for k, v in p.items())
        lines.append(f"  array of {len(argvs)} {what}: {sbatch}")
        if dist:
            ranks = p["nodes"] * p["tasks_per_node"]
            lines.append(
                f"    each job: {ranks} tasks = DD-PPO ranks (one per GPU), each exporting "
                "MASTER_ADDR/MASTER_PORT/RANK/WORLD_SIZE/LOCAL_RANK "
                "(torch.distributed env:// rendezvous; submitit TorchDistributedEnvironment)"
            )
        if what == "evaluations" and len(lines) > 2:
            lines.append("    after the runs (--dependency=afterany:<runs' array>)")
        lines.append(
            "    on timeout or preemption: checkpointed and requeued (--skip-recorded resumes)"
        )
        lines += [f"    python -m benchmark {' '.join(a)}" for a in argvs[:3]]
        if len(argvs) > 3:
            lines.append(f"    ... and {len(argvs) - 3} more")
    return "\n".join(lines)


def submit(
    steps: list[Step],
    flag: str,
    *,
    cluster: str,
    folder: Path,
    slurm=None,
    echo=print,
) -> int:
    """Submit the unrecorded steps through submitit as job arrays (:func:`_arrays`): DD-PPO
    runs as multi-task jobs (``benchmark/launch.py``), other runs, then evaluations (on
    SLURM these wait for the runs: ``--dependency=afterany``; on submitit's local executor,
    for testing, this waits for the runs). Every job is requeued on timeout or preemption.
    Returns the number of failed jobs where it waited for them (local), else 0."""
    from benchmark.launch import Job, Slurm

    slurm = slurm or Slurm()
    try:
        import submitit
    except ImportError:
        raise UsageError("--launcher needs submitit: pip install submitit") from None
    try:
        executor = submitit.AutoExecutor(folder=str(folder), cluster=cluster)
    except RuntimeError as err:  # e.g. 'Could not detect "srun"': not a SLURM node
        raise UsageError(f"submission to {cluster} failed: {err}") from None
    failed, run_jobs, jobs = 0, [], []
    for what, dist, argvs in _arrays(steps, flag):
        executor.update_parameters(**slurm.parameters(dist))
        if what == "evaluations" and run_jobs and cluster == "slurm":
            after = ":".join(sorted({j.job_id.split("_")[0] for j in run_jobs}))
            executor.update_parameters(
                slurm_additional_parameters={"dependency": f"afterany:{after}"}
            )
        elif what == "evaluations" and run_jobs:
            failed += _failures(run_jobs)
            jobs = [j for j in jobs if j not in run_jobs]
        new = _map(executor, Job(dist), argvs, cluster)
        echo(
            f"submitted {len(new)} {what} as job array {new[0].job_id.split('_')[0]}"
            + (f" (logs in {folder})" if what != "evaluations" else "")
            + (
                " (after the runs)"
                if what == "evaluations" and run_jobs and cluster == "slurm"
                else ""
            )
        )
        jobs += new
        if what != "evaluations":
            run_jobs += new
    if cluster != "slurm":
        failed += _failures(jobs)
    return failed


def _map(executor, job, argvs: list[list[str]], cluster: str) -> list:
    try:
        return executor.map_array(job, argvs)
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
