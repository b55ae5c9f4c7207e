"""Shared fixtures: an isolated results directory, and a CLI runner in-process."""

from __future__ import annotations

import pytest


@pytest.fixture
def results_dir(tmp_path, monkeypatch):
    """Point the run store at a temporary results/ so tests never touch the real one."""
    root = tmp_path / "results"
    (root / "runs").mkdir(parents=True)
    monkeypatch.setenv("FGBENCH_RESULTS", str(root))
    # records made in-process stand for a committed tree, as in CI's clean clone, so that
    # the tables admit them while this checkout has uncommitted edits (tests of dirty
    # records write their meta.json themselves)
    monkeypatch.setattr("benchmark.core.runs.git_commit",
                        lambda: {"commit": "0" * 40, "dirty": False})  # fmt: skip
    return root


@pytest.fixture
def cli(capsys):
    """Run ``python -m benchmark ARGS`` in-process; returns (exit code, stdout, stderr)."""
    from benchmark.cli import main

    def run(*args: str):
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse exits for --help and bad options
            code = exc.code
        out, err = capsys.readouterr()
        return code, out, err

    return run


@pytest.fixture
def toy_task():
    """The test-only toy task, registered for one test and removed afterwards."""
    from benchmark.core.registry import TASKS, load_builtins
    from tests.toy_tasks import register_toy

    load_builtins()
    spec = register_toy()
    yield spec
    TASKS._specs.pop("toy", None)
