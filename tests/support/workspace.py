"""A workspace for tests that run commands as a user would: real recorded toy runs under
``results/`` (tests/support/toy_tasks.py), their demos under ``data/``, the environment
that points a command at them, and runners in this process or in a process of its own
(``python -m tests.support.toy_cli``). Used by tests/support/bad_inputs.py and
tests/support/kill_harness.py.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[2]
#: the toy task's small settings: every toy command shares them, so a resume matches
TOY = (
    "--profile",
    "smoke",
    "--set",
    "env.resolution=32",
    "--set",
    "il.demos=4",
    "--set",
    "il.epochs=1",
    "--set",
    "eval.episodes_per_difficulty=2",
    "--no-progress",
)


@dataclass(frozen=True)
class Case:
    """One bad input. ``argv`` may name ``{ws}`` (the workspace), ``{file}`` (a plain file
    in it) and ``{out}`` (a fresh path in it)."""

    id: str
    argv: tuple[str, ...]
    needles: tuple[str, ...]
    code: int = 2
    setup: Callable[[Path], None] | None = None
    process: bool = False  # in a process of its own (``python -m tests.support.toy_cli``)
    signal_at: tuple[str, int] | None = None  # (stage, signal): see tests/support/toy_cli.py
    limit_file_size: int = 0  # RLIMIT_FSIZE in bytes (a full disk), in its own process
    read_only_runs: bool = False  # results/runs made read-only; root's override dropped
    warn_ok: bool = False  # exit 0 with one warning line (a reader that skips a record)
    slow: bool = False  # marked slow (a run in a process of its own that must reach a stage)
    extra_env: dict[str, str] = field(default_factory=dict)


def run_id_of(*argv: str) -> str:
    """The run id that ``benchmark run ARGV`` records (``--set`` values that change the
    config are part of it: ``benchmark/core/runs.py`` ``run_id``)."""
    import argparse

    from benchmark.commands import run as run_cmd
    from benchmark.core.runs import run_id
    from benchmark.validation import resolve_config

    parser = argparse.ArgumentParser()
    run_cmd.add_arguments(parser)
    return run_id(resolve_config(parser.parse_args([a for a in argv if a != "run"])))


def toy_id(agent: str, trainer: str = "bc") -> str:
    """The run id of a toy run of ``agent`` with :data:`TOY`'s settings."""
    from tests.support.toy_tasks import register_toy

    register_toy()
    trainer_args = ("--trainer", trainer) if trainer != "none" else ()
    return run_id_of("--task", "toy", "--agent", agent, *trainer_args, *TOY)


def env_for(ws: Path, **extra: str) -> dict[str, str]:
    """The environment of a command run in workspace ``ws`` (its results/ and data/)."""
    env = {
        **os.environ,
        "FGBENCH_RESULTS": str(ws / "results"),
        "FGBENCH_DATA": str(ws / "data"),
        "FGBENCH_SYNC_VECTOR": "1",
        "PYTHONPATH": str(REPO),
    }
    env.pop("FGBENCH_TEST_PAUSE", None)
    env.update(extra)
    return env


def _json(path: Path, edit: Callable[[dict], None]) -> None:
    obj = json.loads(path.read_text())
    edit(obj)
    path.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")


def build_workspace(ws: Path) -> None:
    """Record real toy runs under ``ws/results`` (demos under ``ws/data``), then lay out the
    unfinished, mismatched and corrupt records that the cases above resume."""
    from benchmark.core import config as c
    from benchmark.validation import resolve_config

    (ws / "results" / "runs").mkdir(parents=True)
    for argv in (
        ("run", "--task", "toy", "--agent", "ef", "--trainer", "bc", *TOY),
        ("run", "--task", "toy", "--agent", "oracle", *TOY),
    ):
        code, _, err = run_in_process(argv, ws)
        assert code == 0, err
    runs = ws / "results" / "runs"
    ef = runs / toy_id("ef")

    def unfinished(agent: str, edit=None) -> Path:
        path = runs / toy_id(agent)
        shutil.copytree(ef, path, ignore=shutil.ignore_patterns(".lock", "summary.json"))
        _json(path / "config.json", lambda cfg: cfg.update(agent=agent))
        if edit:
            edit(path)
        return path

    unfinished("mf")  # holds ef's checkpoint
    unfinished("tied", lambda p: (p / "checkpoint.pt").write_bytes(b"PK\x03\x04 truncated"))
    unfinished(
        "baseline",
        lambda p: ((p / "config.json").write_text("{broken"), (p / "checkpoint.pt").unlink()),
    )
    unfinished("sf", lambda p: (p / "checkpoint.pt").unlink())
    nav = runs / "imagenav__ef__bc__smoke__seed0"  # a toy checkpoint in an imagenav run
    shutil.copytree(ef, nav, ignore=shutil.ignore_patterns(".lock", "summary.json"))
    import argparse

    spec = argparse.Namespace(
        task="imagenav", agent="ef", trainer="bc", profile="smoke", seed=0, overrides=[]
    )
    (nav / "config.json").write_text(json.dumps(c.to_dict(resolve_config(spec))))
    (ws / "file.txt").write_text("a plain file\n")
    shutil.copytree(REPO / "results" / "paper", ws / "results" / "paper")  # for `tables`


def fingerprint(results: Path) -> dict[str, str]:
    """blake2b of every file of every record (run locks are not part of a record)."""
    return {
        str(p.relative_to(results)): hashlib.blake2b(p.read_bytes()).hexdigest()
        for p in sorted(results.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


def case_env(case: Case, ws: Path) -> dict[str, str]:
    """:func:`env_for` plus the case's own variables (``{file}`` formatted)."""
    extra = {k: v.format(ws=ws, file=ws / "file.txt") for k, v in case.extra_env.items()}
    return env_for(ws, **extra)


def argv_of(case: Case, ws: Path) -> list[str]:
    return [a.format(ws=ws, file=ws / "file.txt", out=ws / "out.mcap") for a in case.argv]


def run_in_process(argv, ws: Path, env: dict[str, str] | None = None) -> tuple[int, str, str]:
    """``python -m benchmark ARGV`` in this process (toy task registered)."""
    from benchmark.cli import main
    from benchmark.core.registry import load_builtins
    from tests.support.toy_tasks import register_toy

    load_builtins()
    register_toy()
    env = {k: v for k, v in (env or env_for(ws)).items() if os.environ.get(k) != v}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(argv))
            except SystemExit as exc:  # argparse
                code = exc.code
    finally:
        for k, v in saved.items():
            os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)
    return int(code), out.getvalue(), err.getvalue()


#: run a command as root without the capabilities that override file permissions, so that
#: a read-only directory is read-only to it too (setpriv: util-linux, essential on Debian)
NO_OVERRIDE = ("setpriv", "--bounding-set=-dac_override,-dac_read_search,-fowner", "--")


def launch(args, ws: Path, env: dict[str, str], preexec=None, prefix=()) -> subprocess.Popen:
    """``python -m tests.support.toy_cli ARGS`` in a process group of its own (so that a kill
    reaches its workers too), stdout piped, stderr to ``ws/stderr.txt``."""

    def child() -> None:  # pragma: no cover - runs in the child
        # A background job of a non-interactive shell (CI, nohup ... &) starts with SIGINT
        # ignored, and Python then never raises KeyboardInterrupt: restore what a terminal
        # gives, so that the SIGINT cases test the suite, not how the tests were started.
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        if preexec is not None:
            preexec()

    with open(ws / "stderr.txt", "w") as err:  # a file: a chatty child never blocks on it
        return subprocess.Popen(
            [*prefix, sys.executable, "-m", "tests.support.toy_cli", *args],
            cwd=REPO,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
            preexec_fn=child,
            start_new_session=True,
        )


def wait_for(proc: subprocess.Popen, line: str) -> bool:
    """Read the child's stdout until ``line``; False if it ended first."""
    return any(out.strip() == line for out in proc.stdout)


def finish(proc: subprocess.Popen, ws: Path) -> tuple[int, str, str]:
    out, _ = proc.communicate(timeout=600)
    return proc.returncode, out, (ws / "stderr.txt").read_text()


def run_in_subprocess(case: Case, ws: Path) -> tuple[int, str, str]:
    """The case's command in a process of its own, as the case asks."""
    import resource

    env = case_env(case, ws)
    if case.signal_at:
        env["FGBENCH_TEST_PAUSE"] = case.signal_at[0]

    def preexec() -> None:  # pragma: no cover - runs in the child
        if case.limit_file_size:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write then fails with EFBIG
            resource.setrlimit(resource.RLIMIT_FSIZE, (case.limit_file_size,) * 2)

    if case.read_only_runs:
        (ws / "results" / "runs").chmod(0o555)
    prefix = NO_OVERRIDE if case.read_only_runs and os.geteuid() == 0 else ()
    try:
        proc = launch(argv_of(case, ws), ws, env, preexec, prefix)
        if case.signal_at and wait_for(proc, f"PAUSE {case.signal_at[0]}"):
            proc.send_signal(case.signal_at[1])  # the main process, as Ctrl-C or `kill` would
        return finish(proc, ws)
    finally:
        if case.read_only_runs:
            (ws / "results" / "runs").chmod(0o755)


def run_case(case: Case, ws: Path, *, prepared: bool = False) -> tuple[int, str, str]:
    """Run ``case`` in workspace ``ws`` (its setup first, unless ``prepared``)."""
    if case.setup and not prepared:
        case.setup(ws)
    if case.process:
        return run_in_subprocess(case, ws)
    return run_in_process(argv_of(case, ws), ws, case_env(case, ws))


def complete_episodes(frame: pd.DataFrame, task: str = "imagenav") -> pd.DataFrame:
    """A hand-made episode table with every column of ``task``'s contract
    (``tasks/contract.py``) that it leaves out, at a neutral in-range value, as the tables'
    record check (``benchmark/core/records.py``) requires of a recorded run's."""
    from benchmark.core.registry import TASKS, load_builtins
    from tasks import contract

    load_builtins()
    cls = TASKS.load(task)
    frame = frame.copy()
    kinds = {m.name: m.kind for m in cls.METRICS}
    for column in contract.columns(cls):
        if column not in frame.columns:
            frame[column] = "" if column not in kinds and column != "seed" else 0
    return frame


def fuzz_examples(default: int) -> int:
    """Examples per Hypothesis fuzz test: ``default`` in the default suite (bounded, for
    the CI budget), ``FGBENCH_FUZZ_EXAMPLES`` under ``nox -s fuzz``."""
    return int(os.environ.get("FGBENCH_FUZZ_EXAMPLES", default))


class Evil:
    """A pickle that would create ``marker`` when unpickled (``os.system``): what a
    checkpoint from someone else could do if the suite unpickled it unchecked."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))
