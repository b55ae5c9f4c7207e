"""Determinism (issue 14 item 6): one checkpoint evaluated in fresh processes with 1 and 2
workers gives a byte-identical ``episodes.parquet``, the record's own included; training
with the same seed on CPU gives the same curve and weights (BC/DAgger: test_imitation.py;
PPO with in-process envs: test_ppo_trainer.py). PPO is not bitwise across a resume: see
docs/reliability.md."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.support import kill_harness as K
from tests.support.workspace import REPO, env_for

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out


def _evaluate_again(run_dir, workers: int, out) -> bytes:
    out.mkdir()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "tests.support.eval_checkpoint",
            str(run_dir),
            str(workers),
            str(out),
        ],
        cwd=REPO,
        check=True,
        stdin=subprocess.DEVNULL,
        env=env_for(run_dir.parents[2]),
    )
    return (out / "episodes.parquet").read_bytes()


def _check(argv, ws, tmp_path):
    K.run(argv, ws)
    (run_dir,) = (ws / "results" / "runs").iterdir()
    one, two = (_evaluate_again(run_dir, w, tmp_path / f"w{w}") for w in (1, 2))
    assert one == two == (run_dir / "episodes.parquet").read_bytes()


def test_a_toy_checkpoint_evaluates_byte_identically(tmp_path):
    _check(K.argv("bc"), tmp_path / "ws", tmp_path)


@pytest.mark.slow
def test_an_imagenav_checkpoint_evaluates_byte_identically(tmp_path):
    argv = ["run", "--task", "imagenav", "--agent", "ef", "--profile", "smoke", "--no-progress"]
    _check(argv, tmp_path / "ws", tmp_path)
