"""The sweep behind the tables: its plan, what is recorded, estimates, failures."""

from __future__ import annotations

import contextlib
import json
import os

import pytest

from benchmark import sweep
from benchmark.launch import Slurm
from benchmark.report.table_defs import CAMERA_PERTURBED, FUSION, TABLES
from tests.report.test_tables import fake_run


def test_plan_has_every_seed_runs_first_and_knows_what_is_recorded(results_dir):
    fake_run("ef", [1.0, 0.0])  # imagenav__ef__dagger__mini__seed0, wall 0.1 s
    steps = sweep.plan((FUSION, CAMERA_PERTURBED), "mini", seeds=(0, 2))
    cmds = [s.command() for s in steps]
    assert len(cmds) == len(set(cmds))
    kinds = [s.argv[0] for s in steps]
    assert kinds == sorted(kinds, key=lambda k: k == "eval")  # every run before any eval
    ef = [s for s in steps if s.argv[:5] == ("run", "--task", "imagenav", "--agent", "ef")]
    assert [s.recorded for s in ef] == [True, False] and ef[1].argv[-2:] == ("--seed", "2")
    evals = [s for s in steps if s.argv[0] == "eval" and "imagenav__ef__" in s.argv[2]]
    assert [s.argv[2] for s in evals] == [
        "imagenav__ef__dagger__mini__seed0",
        "imagenav__ef__dagger__mini__seed2",
    ]
    assert all(s.record.parent.name == "evals" for s in evals)
    seconds, unknown = sweep.estimate(steps)
    # the other learned imagenav runs borrow the recorded run's 0.1 s; the blind agent's
    # runs (a reference agent: seconds, not minutes) and the evaluations were never timed
    never = [s for s in steps if s.argv[0] == "eval" or "blind" in s.argv]
    assert seconds > 0 and unknown == len(never)
    text = sweep.describe(steps)
    assert text.startswith(f"sweep: {len(steps)} steps") and "1 recorded" in text


def test_a_failed_step_is_reported_and_the_sweep_goes_on(results_dir, monkeypatch):
    steps = sweep.plan((FUSION,), "mini")
    calls = []

    def call(argv):
        calls.append(argv)
        return 3 if len(calls) == 1 else 0

    monkeypatch.setattr(sweep.subprocess, "call", call)
    lines = []
    assert sweep.run(steps, "--skip-recorded", echo=lines.append) == 1
    assert len(calls) == len(steps) and all(c[-1] == "--skip-recorded" for c in calls)
    assert any("failed (exit 3)" in line and "going on" in line for line in lines)
    assert lines[-1].startswith("failed (exit 3): python -m benchmark run")


def test_the_command_prints_the_plan_and_checks_its_arguments(cli, results_dir):
    code, out, _ = cli("sweep", "--profile", "mini", "--dry-run", "--seeds", "0,1")
    steps = sweep.plan(TABLES, "mini", seeds=(0, 1))
    assert code == 0 and out.startswith(f"sweep: {len(steps)} steps")
    assert not any((results_dir / "runs").iterdir())  # a dry run writes nothing
    for bad, message in (
        (("--only", "nope"), "unknown table 'nope'"),
        (("--seeds", "-1"), "expected seeds >= 0"),
        (("--profile", "nope"), "unknown profile 'nope'"),
    ):
        code, _, err = cli("sweep", "--dry-run", *bad)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_recorded_wall_times_give_the_estimate(results_dir):
    fake_run("ef", [1.0])
    summary = results_dir / "runs" / "imagenav__ef__dagger__mini__seed0" / "summary.json"
    data = json.loads(summary.read_text())
    summary.write_text(json.dumps({**data, "wall_seconds": 600.0}))
    steps = [s for s in sweep.plan((FUSION,), "mini", seeds=(0, 1)) if "ef" in s.argv]
    assert sweep.estimate(steps) == (600.0, 0)  # seed 1 takes what seed 0 took


def _steps(tmp_path):
    return [
        sweep.Step(("run", "--help"), tmp_path / "a", "k", "f"),
        sweep.Step(("eval", "--run", "nope"), tmp_path / "b", "k", "f"),
    ]


def _fake_slurm(tmp_path, monkeypatch):
    """An sbatch that logs its calls and numbers the jobs 4242, 4243, ...; an srun that
    submitit finds; both first on PATH. Returns their folder."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    sbatch = bin_dir / "sbatch"
    sbatch.write_text(
        '#!/bin/sh\nd="$(dirname "$0")"\necho "$@" >> "$d/calls"\n'
        'echo "Submitted batch job $((4241 + $(wc -l < "$d/calls")))"\n'
    )
    sbatch.chmod(0o755)
    (bin_dir / "srun").write_text("#!/bin/sh\nexit 0\n")  # submitit looks for it
    (bin_dir / "srun").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}:{os.environ['PATH']}")
    return bin_dir


def test_submitit_local_runs_the_runs_then_the_evaluations(results_dir, tmp_path):
    pytest.importorskip("submitit")
    lines = []
    failed = sweep.submit(
        _steps(tmp_path),
        "",
        cluster="local",
        folder=tmp_path / "jobs",
        slurm=Slurm(timeout_min=5, gpus=0, cpus=1),
        echo=lines.append,
    )
    assert failed == 1  # the evaluation of a run that does not exist: exit 2
    assert lines[0].startswith("submitted 1 runs as job array")
    assert lines[1].startswith("submitted 1 evaluations as job array")


def test_slurm_submission_scripts_are_job_arrays_with_the_dependency(tmp_path, monkeypatch):
    pytest.importorskip("submitit")
    bin_dir = _fake_slurm(tmp_path, monkeypatch)
    steps = [*_steps(tmp_path), sweep.Step(("run", "--task", "x"), tmp_path / "c", "k", "f")]
    lines = []
    failed = sweep.submit(
        steps,
        "--skip-recorded",
        cluster="slurm",
        folder=tmp_path / "jobs",
        slurm=Slurm(timeout_min=90, gpus=1, cpus=8, partition="gpu"),
        echo=lines.append,
    )
    assert failed == 0  # not waited for
    scripts = sorted((tmp_path / "jobs").glob("*submission.sh"))
    assert len(scripts) == 2 and len((bin_dir / "calls").read_text().splitlines()) == 2
    runs, evals = ((tmp_path / "jobs" / f"{i}_submission.sh").read_text() for i in (4242, 4243))
    assert "--array=0-1" in runs and "--partition=gpu" in runs and "--time=90" in runs
    assert "--gpus-per-node=1" in runs and "--cpus-per-task=8" in runs
    assert "--dependency=afterany:4242" in evals and "--partition=gpu" in evals
    assert "after the runs" in lines[1]


def test_no_slurm_here_is_one_line(tmp_path, monkeypatch):
    pytest.importorskip("submitit")
    from benchmark.core.errors import UsageError

    monkeypatch.setenv("PATH", str(tmp_path))  # neither srun nor sbatch
    with pytest.raises(UsageError, match=r"submission to slurm failed|not found"):
        sweep.submit(
            _steps(tmp_path),
            "",
            cluster="slurm",
            folder=tmp_path / "jobs",
            slurm=Slurm(timeout_min=5, gpus=0, cpus=1),
            echo=lambda _: None,
        )


def test_an_evaluation_of_a_retrained_run_is_not_recorded(results_dir):
    fake_run("ef", [1.0])
    steps = sweep.plan((CAMERA_PERTURBED,), "mini")
    step = next(s for s in steps if s.argv[0] == "eval" and "imagenav__ef__" in s.argv[2])
    step.record.mkdir(parents=True)
    summary = {
        "task": "imagenav-perturbed",
        "agent": "ef",
        "trainer": "dagger",
        "profile": "mini",
        "seed": 0,
        "episodes": 0,
        "wall_seconds": 1.0,
        "metrics": [],
        "aggregates": [],
    }
    (step.record / "summary.json").write_text(json.dumps(summary))
    run_dir = results_dir / "runs" / "imagenav__ef__dagger__mini__seed0"
    started = json.loads((run_dir / "meta.json").read_text())["started"]
    (step.record / "source.json").write_text(json.dumps({"run": run_dir.name, "started": started}))
    assert step.recorded
    (step.record / "source.json").write_text(json.dumps({"run": run_dir.name, "started": "x"}))
    assert not step.recorded  # the run was retrained after this evaluation


def test_an_evaluation_covered_by_a_record_of_several_splits_is_recorded(results_dir):
    """One record of houses-large and houses-novel (an earlier command) holds what the
    cross-domain table's per-split commands ask for; a split it lacks is still to do."""
    from benchmark.report.table_defs import CROSS_DOMAIN

    fake_run("ef", [1.0])
    steps = [
        s
        for s in sweep.plan((CROSS_DOMAIN,), "mini")
        if s.argv[0] == "eval" and "imagenav__ef__" in s.argv[2]
    ]
    assert sorted(s.splits for s in steps) == [
        ("houses-large/val",),
        ("houses-novel/val",),
        ("houses-pybullet/val",),
    ]
    assert not any(s.recorded for s in steps)
    both = results_dir / "evals" / "imagenav__ef__dagger__mini__seed0__on__imagenav__two"
    both.mkdir(parents=True)
    aggs = [{"dataset": d, "split": "val"} for d in ("houses-large", "houses-novel")]
    (both / "summary.json").write_text(json.dumps({"aggregates": aggs}))
    done = {s.splits[0]: s.recorded for s in steps}
    assert done == {
        "houses-large/val": True,
        "houses-novel/val": True,
        "houses-pybullet/val": False,
    }


def test_a_record_made_with_overrides_under_the_plain_id_is_not_counted(results_dir):
    """A record made before run ids held overrides (``--set train.total_steps=256`` under
    the profile's own id) is no result of the profile: the plan does not count it, says
    why, and estimates nothing from it."""
    fake_run("ef", [1.0, 0.0])
    meta_path = results_dir / "runs" / "imagenav__ef__dagger__mini__seed0" / "meta.json"
    summary_path = meta_path.with_name("summary.json")
    meta = json.loads(meta_path.read_text())
    meta["sessions"][0]["argv"] = ["benchmark", "run", "--set", "train.total_steps=256"]
    meta_path.write_text(json.dumps(meta))
    config_path = meta_path.with_name("config.json")
    config = json.loads(config_path.read_text())
    config["train"]["total_steps"] = 256
    config_path.write_text(json.dumps(config))
    summary = json.loads(summary_path.read_text())
    del summary["overrides"]  # as such a record was written
    summary_path.write_text(json.dumps(summary))
    steps = sweep.plan((FUSION,), "mini")
    ef = next(s for s in steps if s.argv[:5] == ("run", "--task", "imagenav", "--agent", "ef"))
    assert not ef.recorded
    text = sweep.describe(steps)
    assert "0 recorded" in text and "its record was made with --set train.total_steps=256" in text


def test_a_ddppo_run_is_one_job_of_one_rank_per_gpu_and_requeues(tmp_path, monkeypatch):
    pytest.importorskip("submitit")
    _fake_slurm(tmp_path, monkeypatch)
    steps = [
        sweep.Step(("run", "--task", "x"), tmp_path / "a", "k", "f", trainer="ddppo"),
        sweep.Step(("run", "--task", "y"), tmp_path / "b", "k", "f", trainer="dagger"),
        sweep.Step(("eval", "--run", "z"), tmp_path / "c", "k", "f"),
    ]
    lines = []
    slurm = Slurm(nodes=2, gpus=4, cpus=6, timeout_min=60, partition="gpu", account="lab")
    sweep.submit(steps, "--skip-recorded", cluster="slurm", folder=tmp_path / "jobs",
                 slurm=slurm, echo=lines.append)  # fmt: skip
    ddppo, runs, evals = (
        (tmp_path / "jobs" / f"{i}_submission.sh").read_text() for i in (4242, 4243, 4244)
    )
    for flag in ("--nodes=2", "--ntasks-per-node=4", "--gpus-per-node=4", "--account=lab"):
        assert flag in ddppo, flag
    assert "--signal=USR2" in ddppo  # submitit checkpoints and requeues at the time limit
    assert "--ntasks-per-node=1" in runs and "--nodes=1" in runs
    assert "--dependency=afterany:4242:4243" in evals
    assert [line.split(" as ")[0] for line in lines] == [
        "submitted 1 DD-PPO runs",
        "submitted 1 runs",
        "submitted 1 evaluations",
    ]


def test_the_paper_dry_run_prints_the_jobs_and_a_labelled_gpu_estimate(results_dir, cli):
    args = ("sweep", "--profile", "paper", "--only", "fusion", "--dry-run", "--gpus", "8")
    code, out, _ = cli(*args, "--launcher", "slurm")
    assert code == 0
    assert "array of 12 DD-PPO runs" in out and "tasks_per_node=8" in out  # 4 agents x 3 seeds
    assert "8 tasks = DD-PPO ranks (one per GPU)" in out
    assert "requeued" in out and "after the runs" not in out  # fusion: runs only
    assert "GPU time: 12 PPO/DD-PPO runs to do (12 x 50M environment steps = 600M)" in out
    assert "no estimate" in out and "--profile paper-ablation" in out  # Table 3: 50M
    assert "array of 3 runs: " in out and "gpus_per_node=1" in out  # blind: one GPU at most
    speed = results_dir / "speed"
    speed.mkdir()
    (speed / "speed-gpu.csv").write_text("name,rate,unit,note\nppo ef,1000,steps/s,cuda: H100\n")
    _, out, _ = cli(*args)
    hours = 12 * 50_000_000 / 1000 / 3600
    assert f"estimated {hours:,.0f} GPU-hours at 1000 steps/s per GPU" in out
    assert "speed-gpu.csv: cuda: H100" in out and "slurm:" not in out


def test_a_local_sweep_starts_ddppo_runs_under_torchrun(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(sweep.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    monkeypatch.setattr(sweep, "local_ranks", lambda: 2)
    steps = [
        sweep.Step(("run", "--task", "x"), tmp_path / "a", "k", "f", trainer="ddppo"),
        sweep.Step(("run", "--task", "y"), tmp_path / "b", "k", "f", trainer="ppo"),
    ]
    assert sweep.run(steps, "--skip-recorded", echo=lambda _: None) == 0
    assert calls[0][1:6] == ["-m", "torch.distributed.run", "--standalone",
                             "--nproc_per_node=2", "-m"]  # fmt: skip
    assert calls[0][6:] == ["benchmark", "run", "--task", "x", "--skip-recorded"]
    assert calls[1][1:3] == ["-m", "benchmark"]


DDPPO_SMOKE = (
    "run", "--task", "imagenav", "--agent", "ef", "--trainer", "ddppo", "--profile", "smoke",
    "--no-progress", "--set", "eval.episodes_per_difficulty=1", "--set",
    "eval.splits=houses/val", "--set", "ppo.sync_frac=1.0",
)  # fmt: skip


def _ddppo_job(tmp_path, monkeypatch, argv, results="results"):
    import submitit

    from benchmark.launch import Job

    monkeypatch.setenv("FGBENCH_RESULTS", str(tmp_path / results))
    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))
    executor = submitit.AutoExecutor(folder=str(tmp_path / "jobs"), cluster="local")
    executor.update_parameters(**Slurm(gpus=2, cpus=1, timeout_min=10).parameters(True))
    return executor.submit(Job(True), list(argv))


def _unlocked(run) -> bool:
    """Whether no process holds ``run``'s lock any more (benchmark/core/locks.py)."""
    from benchmark.core.errors import UsageError
    from benchmark.core.locks import hold_lock, release_lock

    try:
        hold_lock(run)
    except UsageError:
        return False
    release_lock(run)
    return True


@pytest.mark.e2e
@pytest.mark.slow
def test_a_two_rank_ddppo_job_killed_once_resumes_where_the_uninterrupted_job_went(
    tmp_path, monkeypatch
):
    """submitit's local executor runs the launcher's job (2 gloo ranks on the CPU); killed
    after a mid-training checkpoint (its ranks stop with it) and submitted again, the run
    resumes from that checkpoint and finishes its record. With ``train.exact_resume`` and
    ``ppo.sync_frac=1`` it trains on the uninterrupted job's episodes: its curve repeats
    the uninterrupted one's rows, to float rounding after the resume (docs/reliability.md:
    2-rank resumes are not bit for bit; single-process ones are, tests/test_ppo_trainer.py).
    """
    import time

    import pandas as pd
    import torch

    pytest.importorskip("submitit")
    longer = (*DDPPO_SMOKE, "--set", "train.total_steps=384", "--set", "train.exact_resume=true")
    whole = _ddppo_job(tmp_path, monkeypatch, longer, results="whole")  # 6 checkpoints
    assert whole.results() == [0, 0]
    (reference,) = (tmp_path / "whole" / "runs").iterdir()
    job = _ddppo_job(tmp_path, monkeypatch, longer)
    runs = tmp_path / "results" / "runs"
    deadline = time.time() + 400
    ckpt, step_at_kill = None, 0
    while time.time() < deadline and job.state not in ("DONE", "FAILED"):
        found = list(runs.glob("*/checkpoint.pt")) if runs.exists() else []
        if found:
            ckpt = found[0]
            with contextlib.suppress(Exception):  # mid-replace: read it again
                step_at_kill = torch.load(ckpt, weights_only=False)["step"]
            if step_at_kill >= 128:
                break
        time.sleep(0.05)
    assert ckpt is not None, "no checkpoint before the job ended"
    job.cancel()  # the task dies; its ranks get SIGTERM (benchmark/launch.py) and stop
    while time.time() < deadline and not _unlocked(ckpt.parent):
        time.sleep(0.2)
    step_at_kill = torch.load(ckpt, weights_only=False)["step"]
    assert 128 <= step_at_kill < 384, step_at_kill
    again = _ddppo_job(tmp_path, monkeypatch, (*longer, "--resume"))
    assert again.results() == [0, 0]
    (run,) = runs.iterdir()
    assert (run / "summary.json").exists() and (run / "episodes.parquet").exists()
    assert torch.load(run / "checkpoint.pt", weights_only=False)["step"] == 384
    ours, theirs = (pd.read_csv(r / "curve.csv").set_index("step") for r in (run, reference))
    assert list(ours.index) == list(theirs.index) == list(range(64, 385, 64))
    before = ours.index <= step_at_kill
    cols = ["loss_value", "loss_entropy", "num_steps"]
    assert ours.loc[before, cols].equals(theirs.loc[before, cols])
    # the same episodes after the resume: within rounding (fresh episodes: 10-50% apart)
    assert ours[cols].to_numpy() == pytest.approx(theirs[cols].to_numpy(), rel=0.02)


@pytest.mark.e2e
def test_a_two_rank_ddppo_job_runs_through_the_launcher(tmp_path, monkeypatch):
    pytest.importorskip("submitit")
    job = _ddppo_job(tmp_path, monkeypatch, DDPPO_SMOKE)
    assert job.results() == [0, 0]  # both ranks exit 0
    (run,) = (tmp_path / "results" / "runs").iterdir()
    assert run.name.startswith("imagenav__ef__ddppo__smoke__seed0")
    assert (run / "summary.json").exists()
