"""A full disk, for every command that writes: ``run`` (its first write and a later one),
``run --overwrite``, ``demos``, ``episodes`` and ``record``.

The disk fills up in a process of its own: ``RLIMIT_FSIZE`` makes every write past a
size fail with EFBIG, which the suite reports on the same one-line path as ENOSPC
(``benchmark/cli.py``: ``FULL_ERRNOS``), so no mount is needed and nothing skips. Each
command must end with one ``error: cannot write <path>: ...`` line naming a file of its
own and exit 2, leave no debris (no temporary file, no partial dataset, no empty run
directory in the way), keep every record it was to replace byte for byte, and succeed
when run again once there is space, without any cleanup in between. A signal during a
replacement (Ctrl-C) keeps the old record in place too.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import workspace as W

pytestmark = [pytest.mark.filterwarnings("ignore::DeprecationWarning"), pytest.mark.e2e]


def _cli(ws: Path, *argv: str, limit: int = 0) -> tuple[int, str, str]:
    """``python -m tests.support.toy_cli ARGV`` with writes limited to ``limit`` bytes a file (0:
    no limit); stdout and stderr are pipes, which the limit does not reach."""

    def child() -> None:  # pragma: no cover - runs in the child
        if limit:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write then fails with EFBIG
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = subprocess.run(
        [sys.executable, "-m", "tests.support.toy_cli", *argv],
        cwd=W.REPO,
        env=W.env_for(ws),
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        preexec_fn=child,
        timeout=600,
    )
    return proc.returncode, proc.stdout, proc.stderr


def _one_line(err: str, *needles: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("error: cannot write /"), lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def _debris(folder: Path) -> list[str]:
    return sorted(
        str(p.relative_to(folder))
        for p in folder.rglob("*")
        if p.name.endswith(".tmp") or p.name.endswith(".partial")
    )


@pytest.fixture
def ws(tmp_path):
    (tmp_path / "results" / "runs").mkdir(parents=True)
    return tmp_path


RANDOM = ("run", "--task", "toy", "--agent", "random", *W.TOY)


def test_a_run_whose_first_write_fails_can_simply_be_run_again(ws):
    runs = ws / "results" / "runs"
    code, _, err = _cli(ws, *RANDOM, limit=1)
    assert code == 2
    _one_line(err, str(runs))
    assert [p.name for p in runs.iterdir()] == [".failed"]  # nothing in the command's way
    code, _, err = _cli(ws, *RANDOM)
    assert code == 0, err
    (run,) = [p for p in runs.iterdir() if not p.name.startswith(".")]
    assert (run / "summary.json").exists() and not _debris(ws)


def test_a_replacement_that_fails_keeps_the_record(ws):
    runs = ws / "results" / "runs"
    assert _cli(ws, *RANDOM)[0] == 0
    before = W.fingerprint(ws / "results")
    # the replacement's config and meta fit; its episode table does not
    code, _, err = _cli(ws, *RANDOM, "--overwrite", limit=3000)
    assert code == 2
    _one_line(err, ".replacing/")
    after = W.fingerprint(ws / "results")
    assert {k: after.get(k) for k in before} == before  # the record is as it was
    assert all(k.startswith("runs/.failed/") for k in set(after) - set(before))
    assert not list((runs / ".replacing").iterdir()) and not _debris(ws)
    code, _, err = _cli(ws, *RANDOM, "--overwrite")  # space again: it replaces the record
    assert code == 0, err
    (old,) = (runs / ".replaced").iterdir()
    kept = {f"runs/{old.name.rsplit('.', 1)[0]}/{k}": v for k, v in W.fingerprint(old).items()}
    assert kept == {k: v for k, v in before.items() if k.startswith("runs/toy")}


def test_a_replacement_stopped_by_ctrl_c_keeps_the_record(ws):
    oracle = ("run", "--task", "toy", "--agent", "oracle", *W.TOY)
    assert _cli(ws, *oracle)[0] == 0
    before = W.fingerprint(ws / "results")
    env = {**W.env_for(ws), "FGBENCH_TEST_PAUSE": "eval"}
    proc = W.launch([*oracle, "--overwrite"], ws, env)
    assert W.wait_for(proc, "PAUSE eval")
    proc.send_signal(signal.SIGINT)
    code, out, err = W.finish(proc, ws)
    assert code == 130 and "interrupted" in err
    after = W.fingerprint(ws / "results")
    assert {k: after.get(k) for k in before} == before  # the record is where it was
    assert "the recorded run" in out and "stays at" in out


def test_demos_on_a_full_disk_leave_no_partial_dataset(ws):
    out = ws / "demos-out"
    argv = (
        "demos",
        "--task",
        "toy",
        "--episodes",
        "2",
        "--profile",
        "smoke",
        "--set",
        "env.resolution=32",
        "--out",
        str(out),
        "--no-progress",
    )
    code, _, err = _cli(ws, *argv, limit=4000)
    assert code == 2
    _one_line(err, str(ws))
    assert not out.exists() and not _debris(ws)
    code, stdout, err = _cli(ws, *argv)  # not "exists; pass --overwrite"
    assert code == 0 and "wrote 2 episodes" in stdout, err


@pytest.mark.slow
def test_episodes_and_record_on_a_full_disk(ws):
    episodes = (
        "episodes",
        "--dataset",
        "rooms",
        "--split",
        "val",
        "--scenes",
        "1",
        "--workers",
        "1",
    )
    code, _, err = _cli(ws, *episodes, "--no-progress", limit=2000)
    assert code == 2
    _one_line(err, str(ws / "data"), ".json.gz")
    assert not _debris(ws)
    assert _cli(ws, *episodes, "--no-progress")[0] == 0
    mcap = ws / "x.mcap"
    record = (
        "record",
        "--task",
        "imagenav",
        "--agent",
        "oracle",
        "--episodes",
        "1",
        "--dataset",
        "rooms",
        "--resolution",
        "32",
        "--max-steps",
        "30",
        "--out",
        str(mcap),
        "--no-progress",
    )
    code, _, err = _cli(ws, *record, limit=20_000)
    assert code == 2
    _one_line(err, str(mcap))
    assert not mcap.exists() and not list(ws.glob(".x.mcap*"))
    code, _, err = _cli(ws, *record)
    assert code == 0 and mcap.stat().st_size > 20_000, err
    assert oct(os.stat(mcap).st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
