"""Bad values fail before a run exists; a live run is locked; a failed attempt never
blocks the same command; one corrupt record does not stop the tables."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmark.core import config as c
from benchmark.core.errors import UsageError
from benchmark.core.runs import Run, release_lock

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out


def _bounded(task: str) -> list[tuple[str, float | None, float | None]]:
    cfg = c.RunConfig(task=task, agent="ef", trainer="dagger", profile="smoke")
    rules = c.field_rules(cfg)
    return [(k, *r["bounds"]) for k, r in sorted(rules.items()) if "bounds" in r]


@settings(max_examples=60, deadline=None)
@given(data=st.data(), task=st.sampled_from(["imagenav", "rearrange"]))
def test_every_fields_own_bounds_are_enforced(data, task):
    """Each bound written on a field (``config.setting``) refuses a value beyond it, with
    a one-line error naming the key and the rule."""
    from benchmark.core.registry import TASKS, load_builtins
    from benchmark.validation import check_values

    load_builtins()
    key, lo, hi = data.draw(st.sampled_from(_bounded(task)))
    cfg = c.RunConfig(task=task, agent="ef", trainer="dagger", profile="smoke")
    hint = c.settable_keys(cfg).get(key, int)
    side = data.draw(st.sampled_from([s for s, b in (("lo", lo), ("hi", hi)) if b is not None]))
    step = data.draw(st.integers(1, 1000))
    bad = (lo - step if side == "lo" else hi + step) if hint is int else None
    if hint is float:
        bad = lo - step * max(abs(lo), 1e-6) if side == "lo" else hi * (1 + step)
    if key == "seed":
        cfg.seed = bad
    else:
        section, name = key.split(".")
        setattr(getattr(cfg, section), name, bad)
    with pytest.raises(UsageError) as err:
        check_values(cfg, TASKS.get(task))
    assert "must be" in str(err.value) and key.split(".")[-1] in str(err.value)
    assert len(str(err.value).splitlines()) == 1


@pytest.mark.parametrize(
    ("profile", "setting", "message"),
    [
        ("smoke", "env.resolution=0", "env.resolution=0: must be in [32, 1024]"),
        ("smoke", "il.lr=0", "il.lr=0.0: must be >= 1e-12"),
        ("smoke", "ppo.gamma=1.5", "ppo.gamma=1.5: must be in [0, 1]"),
        ("smoke", "eval.episodes_per_difficulty=0", "eval.episodes_per_difficulty=0: must be >= 1"),
        ("smoke", "il.dagger_beta0=3", "il.dagger_beta0=3.0: must be in [0, 1]"),
        ("mini", "policy.memory=lstm", "unknown policy memory 'lstm'"),
        ("mini", "il.class_weighting=x", "unknown class weighting 'x'"),
        ("mini", "il.lr_schedule=step", "unknown learning-rate schedule 'step'"),
        ("mini", "train.precision=fp64", "unknown precision 'fp64'"),
        ("mini", "il.demo_noise=2", "il.demo_noise=2.0: must be in [0, 1]"),
        ("mini", "il.record_workers=0", "il.record_workers=0: must be in [1, 1024]"),
        ("mini", "env.train_difficulties=hard", "unknown bin 'hard' of dataset 'rooms'"),
        ("mini", "eval.difficulties=hard", "dataset 'rooms' has none of these bins"),
    ],
)
def test_bad_values_fail_before_a_run_exists(cli, results_dir, profile, setting, message):
    code, _, err = cli(
        "run", "--task", "imagenav", "--agent", "ef", "--profile", profile, "--set", setting
    )
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not any((results_dir / "runs").iterdir())


def _cfg() -> c.RunConfig:
    return c.RunConfig(task="imagenav", agent="oracle", trainer="none", profile="smoke")


def test_a_live_run_is_locked_and_a_dead_one_is_not(results_dir):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import time; from benchmark.core import config as c; "
            "from benchmark.core.runs import Run;"
            "Run.open(c.RunConfig(task='imagenav', agent='oracle', trainer='none', "
            "profile='smoke')); print('ready', flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "ready"
        for kwargs in ({"resume": True}, {"overwrite": True}, {}):
            with pytest.raises(UsageError, match=rf"in use by process {holder.pid} "):
                Run.open(_cfg(), **kwargs)
    finally:
        holder.kill()
        holder.wait()
    time.sleep(0.1)
    run = Run.open(_cfg(), resume=True)  # the kernel released the killed process's lock
    assert run.path.exists()
    release_lock(run.path)


def test_a_failed_attempt_is_moved_aside(cli, results_dir, monkeypatch):
    from benchmark import evaluation

    original = evaluation.evaluate

    def broken(*args, **kwargs):
        raise RuntimeError("simulated evaluation failure")

    monkeypatch.setattr(evaluation, "evaluate", broken)
    args = ("run", "--task", "imagenav", "--agent", "oracle", "--profile", "smoke")
    with pytest.raises(RuntimeError, match="simulated"):
        cli(*args)
    assert not (results_dir / "runs" / "imagenav__oracle__none__smoke__seed0").exists()
    assert len(list((results_dir / "runs" / ".failed").iterdir())) == 1
    monkeypatch.setattr(evaluation, "evaluate", original)  # (not undo(): results_dir's env)
    code, _, err = cli(*args, "--set", "eval.episodes_per_difficulty=1")  # not blocked
    assert code == 0, err


def test_tables_skip_a_corrupt_record(results_dir, cli, capsys):
    import shutil

    from tests.report.test_tables import PAPER, fake_run

    shutil.copytree(PAPER, results_dir / "paper")
    fake_run("ef", [1.0, 0.0])
    bad = results_dir / "runs" / "imagenav__baseline__dagger__mini__seed0"
    bad.mkdir()
    (bad / "summary.json").write_text("{broken")
    (bad / "episodes.parquet").write_bytes(b"")
    code, out, err = cli("tables", "--profile", "mini")
    assert code == 0 and "50.0 [" in out  # EF's table is still built
    assert f"skipping run {bad.name}: summary.json: not JSON" in err
    json.loads(
        (results_dir / "runs" / "imagenav__ef__dagger__mini__seed0" / "summary.json").read_text()
    )


def _locked_elsewhere(lock_file) -> bool:
    code = (
        "import fcntl, sys; f = open(sys.argv[1], 'a+')\n"
        "try:\n    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB); print('free')\n"
        "except BlockingIOError:\n    print('held')"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(lock_file)], capture_output=True, text=True, check=True
    )
    return out.stdout.strip() == "held"


def test_lock_follows_a_recreated_directory_and_a_refused_open_holds_nothing(results_dir):
    import shutil

    run = Run.open(_cfg())
    assert _locked_elsewhere(run.path / ".lock")
    shutil.move(str(run.path), str(results_dir / "moved"))
    again = Run.open(_cfg())  # a new directory: its own lock, really held
    assert _locked_elsewhere(again.path / ".lock")
    (again.path / "summary.json").write_text("{}")
    with pytest.raises(UsageError, match="already recorded"):
        Run.open(_cfg())
    assert not _locked_elsewhere(again.path / ".lock")  # refused: released


def test_a_checkpoint_that_would_run_code_is_refused_before_any_of_it_runs(tmp_path):
    import torch

    from baselines import checkpoint as ckpt
    from tests.support.workspace import Evil

    marker = tmp_path / "pwned"
    path = tmp_path / "checkpoint.pt"
    torch.save({"format": ckpt.FORMAT, "payload": Evil(str(marker))}, path)
    with pytest.raises(UsageError, match=r"holds 'posix.system'.*refused without loading it"):
        ckpt.load(path)
    assert not marker.exists()
    torch.save({"format": ckpt.FORMAT, "identity": {}, "x": torch.zeros(2)}, path)
    assert torch.equal(ckpt.load(path)["x"], torch.zeros(2))  # tensors and containers load


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this machine has CUDA")
def test_cuda_on_a_machine_without_it_is_one_line(cli, results_dir):
    code, _, err = cli(
        "run",
        "--task",
        "imagenav",
        "--agent",
        "ef",
        "--profile",
        "smoke",
        "--set",
        "device=cuda",
        "--dry-run",
    )
    assert code == 2 and "no CUDA device" in err and len(err.strip().splitlines()) == 1
    assert not (results_dir / "runs").exists() or not any((results_dir / "runs").iterdir())


def test_records_are_written_with_the_umask_mode(tmp_path):
    from benchmark.core.runs import atomic_write_bytes, file_mode

    old = os.umask(0o027)
    try:
        atomic_write_bytes(tmp_path / "a.json", b"{}")
        assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o640 == file_mode()
    finally:
        os.umask(old)
    atomic_write_bytes(tmp_path / "b.json", b"{}")
    assert (tmp_path / "b.json").stat().st_mode & 0o777 == 0o666 & ~old
    assert not list(tmp_path.glob(".*.tmp"))
