"""End-to-end runs through the command line on the smoke profile (the CI-sized path).

The headline command (FGPrompt-EF on rearrange: demos, BC, DAgger, evaluation), PPO on
ImageNav killed mid-training and resumed, and the refusal to overwrite a recorded run.
"""

from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from tests.support.workspace import run_id_of

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out

SMOKE = ["--profile", "smoke", "--no-progress"]


@pytest.fixture
def isolated(results_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))
    return results_dir


def test_headline_rearrange_ef(cli, isolated):
    code, out, err = cli("run", "--task", "rearrange", "--agent", "ef", *SMOKE)
    assert code == 0, err[-2000:]
    run = isolated / "runs" / "rearrange__ef__dagger__smoke__seed0"
    summary = json.loads((run / "summary.json").read_text())
    assert summary["trainer"] == "dagger" and summary["episodes"] == 6
    assert summary["metrics"] == ["success", "fixed_strict", "energy_remaining"]
    assert "| tabletop" in out and "ENERGY_REMAINING" in out
    curve = pd.read_csv(run / "curve.csv")
    assert {"record-demos", "bc", "record-dagger1", "dagger1"} <= set(curve["stage"])
    episodes = pd.read_parquet(run / "episodes.parquet")
    assert len(episodes) == 6 and episodes["energy_remaining"].notna().all()
    # a recorded run is never silently replaced
    before = (run / "summary.json").read_bytes()
    code, out, err = cli("run", "--task", "rearrange", "--agent", "ef", *SMOKE)
    assert code == 2 and "already recorded" in err and "--overwrite" in err
    assert (run / "summary.json").read_bytes() == before
    code, out, _ = cli("run", "--task", "rearrange", "--agent", "ef", "--skip-recorded", *SMOKE)
    assert code == 0 and "not rerun" in out


def test_ppo_killed_mid_training_resumes(isolated, tmp_path):
    env = {**os.environ, "FGBENCH_RESULTS": str(isolated), "FGBENCH_DATA": str(tmp_path / "d")}
    sets = [
        "train.total_steps=320",
        "train.checkpoint_interval=32",
        "eval.splits=houses/val",
        "eval.episodes_per_difficulty=1",
    ]
    args = [
        sys.executable,
        "-m",
        "benchmark",
        "run",
        "--task",
        "imagenav",
        "--agent",
        "ef",
        *SMOKE,
        *[a for s in sets for a in ("--set", s)],
    ]
    run = isolated / "runs" / run_id_of(*args[args.index("run") + 1 :])
    proc = subprocess.Popen(
        args,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    deadline = time.monotonic() + 240
    while not (run / "checkpoint.pt").exists() and time.monotonic() < deadline:
        assert proc.poll() is None, proc.stdout.read().decode()[-2000:]
        time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)  # the whole group: the env workers too
    proc.wait()
    assert (run / "checkpoint.pt").exists() and not (run / "summary.json").exists()
    steps_before = pd.read_csv(run / "curve.csv")["step"].max()

    again = subprocess.run(args, env=env, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    assert again.returncode == 2 and "--resume" in again.stderr  # unfinished: not restarted

    done = subprocess.run(
        [*args, "--resume"],
        env=env,
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    curve = pd.read_csv(run / "curve.csv")
    assert curve["step"].max() == 320 and curve["step"].is_monotonic_increasing
    assert curve["step"].iloc[0] <= steps_before < 320
    meta = json.loads((run / "meta.json").read_text())
    assert [s["resume"] for s in meta["sessions"]] == [False, True]
    assert (run / "summary.json").exists()


def _read_until(proc, pattern: bytes, timeout: float) -> bytes:
    """The child's output (stdout and stderr merged) up to the first match of ``pattern``;
    read in raw chunks, as tqdm redraws its bar with carriage returns, not newlines. Fails
    if the child exits first or nothing matches within ``timeout`` seconds."""
    fd, out, deadline = proc.stdout.fileno(), b"", time.monotonic() + timeout
    while not re.search(pattern, out):
        left = deadline - time.monotonic()
        tail = out.decode(errors="replace")[-2000:]
        assert left > 0, f"no {pattern!r} within {timeout:.0f} s:\n{tail}"
        if select.select([fd], [], [], left)[0]:
            chunk = os.read(fd, 65536)
            assert chunk, f"the run ended before {pattern!r}:\n{tail}"
            out += chunk
    return out


def _group(pgid: int) -> dict[int, int]:
    """pid -> parent pid of the processes in process group ``pgid`` (read from /proc)."""
    out = {}
    for entry in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()  # after "(comm)": state ppid pgrp
        except OSError:  # exited meanwhile
            continue
        if int(fields[2]) == pgid:
            out[int(entry)] = int(fields[1])
    return out


def test_sigterm_stops_the_evaluation_workers_too(isolated, tmp_path):
    env = {**os.environ, "FGBENCH_RESULTS": str(isolated), "FGBENCH_DATA": str(tmp_path / "d")}
    args = [
        sys.executable,
        "-m",
        "benchmark",
        "run",
        "--task",
        "imagenav",
        "--agent",
        "blind",
        "--profile",
        "smoke",
        "--set",
        "eval.workers=2",
        "--set",
        "eval.splits=houses/val",
        "--set",
        "eval.episodes_per_difficulty=40",
    ]
    proc = subprocess.Popen(
        args,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        # Evaluating: the progress bar counts a first batch of the 120 episodes done by the
        # two pool workers (which start in ~10-20 s on a busy 2-core machine).
        _read_until(proc, rb"eval imagenav:[^\r\n]*\| *[1-9]\d*/120 ", timeout=180)
        assert proc.poll() is None
        # The pool's 2 workers: forked by multiprocessing's forkserver, a child of the run.
        group = _group(proc.pid)
        workers = [pid for pid, parent in group.items() if parent in group and parent != proc.pid]
        assert len(workers) == 2, group
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    os.kill(proc.pid, signal.SIGTERM)  # the main process only, not its process group
    out = proc.communicate(timeout=60)[0].decode(errors="replace")
    assert proc.returncode == 128 + signal.SIGTERM and "error: terminated" in out
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)  # anything left in the session's process group?
        except ProcessLookupError:
            break
        time.sleep(0.5)
    else:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("worker processes outlived the terminated run")
    record = isolated / "runs" / run_id_of(*args[args.index("run") + 1 :])
    assert "__set-" in record.name and not (record / "summary.json").exists()
