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
    monkeypatch.setattr(
        "benchmark.core.runs.git_commit", lambda: {"commit": "0" * 40, "dirty": False}
    )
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
    from tests.support.toy_tasks import register_toy

    load_builtins()
    spec = register_toy()
    yield spec
    TASKS._specs.pop("toy", None)


#: The toy EF run that tests of trained runs share (``toy_ef_run``).
TOY_TRAINED = (
    "--profile",
    "smoke",
    "--set",
    "il.demos=4",
    "--set",
    "env.resolution=32",
    "--set",
    "eval.episodes_per_difficulty=3",
)


@pytest.fixture(scope="session")
def toy_ef_run(tmp_path_factory):
    """One toy EF run trained by BC for the whole session, from a "committed" tree (tests
    copy it into their own results/); its directory."""
    from benchmark.cli import main
    from benchmark.core.registry import TASKS, load_builtins
    from tests.support.toy_tasks import register_toy

    root = tmp_path_factory.mktemp("trained")
    load_builtins()
    had_toy = "toy" in TASKS.names()
    register_toy()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("FGBENCH_DATA", str(root / "data"))
        mp.setenv("FGBENCH_RESULTS", str(root / "results"))
        mp.setattr("benchmark.core.runs.git_commit", lambda: {"commit": "0" * 40, "dirty": False})
        argv = ["run", "--task", "toy", "--agent", "ef", "--trainer", "bc", *TOY_TRAINED]
        assert main(argv) == 0
    if not had_toy:
        TASKS._specs.pop("toy", None)
    (run,) = (root / "results" / "runs").iterdir()
    return run


@pytest.fixture
def trained(toy_ef_run, toy_task, results_dir, tmp_path, monkeypatch):
    """A copy of the session's toy EF run in this test's results/ (the toy task registered,
    its own data/)."""
    import shutil

    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))
    shutil.copytree(toy_ef_run, results_dir / "runs" / toy_ef_run.name)
    return results_dir / "runs" / toy_ef_run.name
