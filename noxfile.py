"""nox sessions of the suite: tests, fuzz, smoke, demo, ablations, tables, report, bench, lint.

All sessions share the one environment in ``.venv`` that ``scripts/bootstrap.sh``
creates (torch and its CUDA libraries are ~9 GB; installing them per session would cost
minutes and disk each time). Each session first re-runs the bootstrap, which returns at
once when ``pyproject.toml`` has not changed. Use ``nox -s NAME`` or, without nox on
PATH, ``.venv/bin/python -m nox -s NAME``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nox

ROOT = Path(__file__).resolve().parent
PY = str(ROOT / ".venv" / "bin" / "python")
nox.options.default_venv_backend = "none"
nox.options.sessions = ["lint", "tests"]


def _env(session: nox.Session) -> None:
    session.run("bash", str(ROOT / "scripts" / "bootstrap.sh"), external=True)


def _bench(session: nox.Session, *args: str) -> None:
    session.run(PY, "-m", "benchmark", *args, external=True)


@nox.session
def tests(session: nox.Session) -> None:
    """The default test suite (not slow, not gpu): the README's test command runs this."""
    _env(session)
    session.run(PY, "-m", "pytest", "-p", "no:cacheprovider", *session.posargs, external=True)


@nox.session
def quick(session: nox.Session) -> None:
    """The quick tier a developer runs on every change (under 2 minutes on 2 cores): the
    default suite less the ``e2e`` tests (whole commands in processes of their own, the
    fuzz suites, the shipped models' replays). CI runs the whole default suite (``tests``)."""
    _env(session)
    session.run(
        PY,
        "-m",
        "pytest",
        "-p",
        "no:cacheprovider",
        "-m",
        "not slow and not gpu and not e2e",
        "-q",
        *session.posargs,
        external=True,
    )


@nox.session
def lint(session: nox.Session) -> None:
    """ruff check and ruff format --check."""
    _env(session)
    session.run(PY, "-m", "ruff", "check", ".", external=True)
    session.run(PY, "-m", "ruff", "format", "--check", ".", external=True)


#: Examples per Hypothesis fuzz test under ``nox -s fuzz`` (the default suite draws 25-40).
FUZZ_EXAMPLES = "500"
FUZZ_TESTS = ("tests/test_fuzz_settings.py", "tests/test_fuzz_records.py")


@nox.session
def fuzz(session: nox.Session) -> None:
    """The Hypothesis fuzz suites at length: generated --set values for every key and
    generated corruptions of every record file (docs/reliability.md); ~20 min on 2 cores.
    ``nox -s fuzz -- -x`` stops at the first falsifying example."""
    _env(session)
    session.run(
        PY,
        "-m",
        "pytest",
        *FUZZ_TESTS,
        "-p",
        "no:cacheprovider",
        *session.posargs,
        env={"FGBENCH_FUZZ_EXAMPLES": FUZZ_EXAMPLES},
        external=True,
    )


@nox.session
def bench(session: nox.Session) -> None:
    """pytest-benchmark figures (env steps/s, agent forward/backward, matchers, ...)."""
    _env(session)
    session.run(
        PY,
        "-m",
        "pytest",
        "tests/perf",
        "--benchmark-only",
        "-m",
        "not gpu",
        "-p",
        "no:cacheprovider",
        "--benchmark-columns=mean,stddev,ops,rounds",
        *session.posargs,
        external=True,
    )


def _available_runs() -> tuple[list[tuple[str, str]], list[str]]:
    """Every (task, agent) pair whose implementation exists, and what was skipped."""
    sys.path.insert(0, str(ROOT))
    from benchmark.core.registry import AGENTS, TASKS, TRAINERS, load_builtins

    load_builtins()
    pairs, skipped = [], []
    for task in TASKS:
        for agent in AGENTS:
            missing = [
                n
                for n, ok in (
                    (f"task {task.name}", TASKS.available(task.name)),
                    (f"agent {agent.name}", AGENTS.available(agent.name)),
                    ("trainer ppo", not agent.trainable or TRAINERS.available("ppo")),
                )
                if not ok
            ]
            if missing:
                skipped.append(f"{task.name} x {agent.name} ({', '.join(missing)} not implemented)")
            else:
                pairs.append((task.name, agent.name))
    return pairs, skipped


@nox.session
def smoke(session: nox.Session) -> None:
    """Every implemented task x agent end-to-end on the smoke profile (CI-sized)."""
    _env(session)
    pairs, skipped = _available_runs()
    for line in skipped:
        session.log(f"skip {line}")
    for task, agent in pairs:
        _bench(
            session,
            "run",
            "--task",
            task,
            "--agent",
            agent,
            "--profile",
            "smoke",
            "--overwrite",
            "--no-progress",
        )


#: Shipped models (results/models/) the demo evaluates, and on how many episodes per
#: difficulty of each of their splits (no controls): a few minutes on 2 cores.
DEMO_MODELS = (("rearrange__ef__dagger__mini__seed0", 5), ("imagenav__ef__dagger__mini__seed0", 10))


@nox.session
def demo(session: nox.Session) -> None:
    """The README's main job: the headline command on the smoke profile (FGPrompt-EF on
    rearrange: demos, BC, DAgger, evaluation), then the oracle on ImageNav; each prints its
    results table. Then the trained models shipped in results/models/ (FGPrompt-EF of the
    mini protocol), each evaluated on the first episodes of its run's splits, its table
    printed beside how many of those episodes are identical to the run's record."""
    _env(session)
    for task, agent in (("rearrange", "ef"), ("imagenav", "oracle")):
        _bench(
            session,
            "run",
            "--task",
            task,
            "--agent",
            agent,
            "--profile",
            "smoke",
            "--overwrite",
            *session.posargs,
        )
    for name, per_level in DEMO_MODELS:
        model = ROOT / "results" / "models" / name
        if not (model / "config.json").exists():
            session.log(f"no shipped model {name}: skipped")
            continue
        # one worker: the schedule `benchmark export` checked the model under (rearrangement's
        # physics noise depends on what ran before in the same env)
        _bench(
            session,
            "eval",
            "--model",
            str(model),
            "--set",
            f"eval.episodes_per_difficulty={per_level}",
            "--set",
            "eval.controls=",
            "--set",
            "eval.workers=1",
            "--overwrite",
            *session.posargs,
        )


@nox.session
def ablations(session: nox.Session) -> None:
    """The runs behind the paper's tables, then the tables:
    ``nox -s ablations -- mini [--only TABLE ...] [--seeds 0,1,2] [--dry-run]``."""
    _env(session)
    profile = session.posargs[0] if session.posargs else "smoke"
    # benchmark sweep prints the plan, skips recorded runs and evaluations (smoke redoes
    # them: they are cheap and git-ignored), goes on past a failure and exits 1 if any.
    _bench(session, "sweep", "--profile", profile, *session.posargs[1:])


@nox.session
def tables(session: nox.Session) -> None:
    """Rebuild results/tables/ from recorded runs."""
    _env(session)
    _bench(session, "tables", *session.posargs)


@nox.session
def report(session: nox.Session) -> None:
    """The browsable HTML report of the recorded results: ``nox -s report [-- --profile
    mini]`` writes results/report/[PROFILE/]index.html (open it from the file system)."""
    _env(session)
    _bench(session, "report", *session.posargs)
