"""Generated corruptions of every record file (Hypothesis): truncation, random bytes,
valid JSON of the wrong shape, a field dropped or of the wrong type, a parquet file that
is not an episode table, metric values out of their range.

A workspace holds a finished EF run and the blind agent's (mini, imagenav) and an
unfinished MF run. Each example corrupts one file of one of them, then every reader
meets it:

- the tables (``load_runs`` and the mini fusion table) print either exactly what they
  print for the intact workspace or exactly what they print without that record, with at
  most one line on stderr, a ``warning: skipping ...`` naming the record: a corrupt
  record never changes a printed number;
- ``run --skip-recorded --dry-run``, ``eval --run``, ``runs`` and ``sweep --dry-run``:
  exit 0, or exit 2 with one ``error:`` line, never a traceback;
- a resume of the unfinished run: accepted, or refused with a one-line error that
  leaves its files as they were;

and every file of every record is byte-identical afterwards (the tables' own output
aside). ``nox -s fuzz`` draws many more examples (``FGBENCH_FUZZ_EXAMPLES``).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
from pathlib import Path
from unittest import mock

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from benchmark import cli, reporting
from benchmark.core import config as c
from benchmark.core.errors import UsageError
from benchmark.core.runs import Run, profile_config
from tests.support import workspace as W

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out

REPO = Path(__file__).resolve().parents[1]
EF, BLIND, MF = (
    "imagenav__ef__dagger__mini__seed0",
    "imagenav__blind__none__mini__seed0",
    "imagenav__mf__dagger__mini__seed0",
)
TARGETS = [
    (EF, "summary.json"),
    (EF, "config.json"),
    (EF, "meta.json"),
    (EF, "episodes.parquet"),
    (BLIND, "summary.json"),
    (BLIND, "episodes.parquet"),
    (MF, "config.json"),
    (MF, "meta.json"),
    (MF, "curve.csv"),
]
JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=6),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=6,
)


def _cfg(agent: str, trainer: str) -> c.RunConfig:
    return profile_config(
        c.RunConfig(task="imagenav", agent=agent, profile="mini", trainer=trainer)
    )


def _finished(agent: str, trainer: str, successes: list[float]) -> None:
    n = len(successes)
    episodes = W.complete_episodes(
        pd.DataFrame(
            {
                "task": "imagenav",
                "dataset": "rooms",
                "split": "val",
                "difficulty": "easy",
                "episode_id": [str(i) for i in range(n)],
                "control": "",
                "success": successes,
                "spl": [s * 0.5 for s in successes],
                "soft_spl": 0.5,
                "num_steps": 10,
            }
        )
    )
    reporting.record_evaluation(Run.open(_cfg(agent, trainer)), episodes, wall_seconds=0.1)


@pytest.fixture(scope="module")
def golden(tmp_path_factory):
    """The intact workspace, and what the tables print for it and without each record."""
    root = tmp_path_factory.mktemp("fuzz-records")
    results = root / "golden"
    with (
        _env(results),
        mock.patch("benchmark.core.runs.git_commit", lambda: {"commit": "0" * 40, "dirty": False}),
    ):
        _finished("ef", "dagger", [1.0, 1.0, 0.0, 1.0, 0.0, 1.0])
        _finished("blind", "none", [0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
        unfinished = Run.open(_cfg("mf", "dagger"))
        unfinished.append_curve({"stage": "fit", "step": 1, "loss": 0.5})
    from benchmark.core.locks import release_lock

    release_lock(unfinished.path)
    shutil.copytree(REPO / "results" / "paper", results / "paper")
    printed = {"intact": _tables(results)[0]}
    for record in (EF, BLIND):
        without = root / f"without-{record}"
        shutil.copytree(results, without)
        shutil.rmtree(without / "runs" / record)
        printed[record] = _tables(without)[0]
    assert printed["intact"] != printed[EF] != printed[BLIND]  # the baselines differ
    return results, printed


@contextlib.contextmanager
def _env(results: Path):
    with mock.patch.dict(os.environ, {"FGBENCH_RESULTS": str(results)}):
        yield


def _tables(results: Path) -> tuple[list[str], str]:
    """The fusion table's printed rows and verdicts (mini), and what went to stderr."""
    from benchmark.report.table_defs import FUSION
    from benchmark.report.tables import build_all

    out: list[str] = []
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        build_all((FUSION,), root=results, profile="mini", echo=out.append)
    lines = [line for text in out for line in text.splitlines()]
    return [line for line in lines if line.startswith(("|", "- "))], err.getvalue()


def _cli(results: Path, *argv: str) -> tuple[int, str]:
    err = io.StringIO()
    with _env(results), contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = cli.main(list(argv))
    return code, err.getvalue()


@st.composite
def corruptions(draw) -> tuple[str, str, str, object]:
    record, name = draw(st.sampled_from(TARGETS))
    kinds = ["truncate", "bytes", "json"]
    kinds += ["field"] if name.endswith(".json") else []
    kinds += ["schema", "range"] if name.endswith(".parquet") else []
    kind = draw(st.sampled_from(kinds))
    if kind == "truncate":
        arg = draw(st.floats(min_value=0, max_value=0.99))
    elif kind == "bytes":
        arg = draw(st.binary(max_size=64))
    elif kind == "json":
        arg = draw(JSON)
    elif kind == "field":
        arg = (
            draw(
                st.sampled_from(
                    [
                        "task",
                        "agent",
                        "seed",
                        "episodes",
                        "metrics",
                        "aggregates",
                        "sessions",
                        "wall_seconds",
                        "env",
                        "ppo",
                        "profile",
                        "overrides",
                    ]
                )
            ),
            draw(st.one_of(st.just("<drop>"), JSON)),
        )
    elif kind == "schema":
        arg = draw(st.sampled_from(["drop", "rename", "strings", "empty", "other"]))
    else:
        arg = (
            draw(st.sampled_from(["success", "spl", "soft_spl", "num_steps", "collisions"])),
            draw(st.sampled_from([1.5, -0.1, float("nan"), -3.0, 2.5, float("inf")])),
        )
    return record, name, kind, arg


def corrupt(path: Path, kind: str, arg) -> None:
    data = path.read_bytes()
    if kind == "truncate":
        path.write_bytes(data[: int(len(data) * arg)])
    elif kind == "bytes":
        path.write_bytes(arg)
    elif kind == "json":
        path.write_text(json.dumps(arg))
    elif kind == "field":
        obj = json.loads(data)
        key, value = arg
        if value == "<drop>":
            obj.pop(key, None)
        elif key in obj:  # a field of the wrong type or shape (the same value is no fault)
            obj[key] = value
        path.write_text(json.dumps(obj))
    elif kind == "schema":
        frame = pd.read_parquet(path)
        frame = {
            "drop": lambda f: f.drop(columns=["success"]),
            "rename": lambda f: f.rename(columns={"episode_id": "id"}),
            "strings": lambda f: f.astype(str),
            "empty": lambda f: f.iloc[:0],
            "other": lambda f: pd.DataFrame({"x": [1, 2]}),
        }[arg](frame)
        frame.to_parquet(path)
    else:
        column, value = arg
        frame = pd.read_parquet(path)
        frame[column] = frame[column].astype(float)
        frame.loc[frame.index[-1], column] = value
        frame.to_parquet(path)


def _files(results: Path) -> dict[str, str]:
    return {k: v for k, v in W.fingerprint(results).items() if not k.startswith("tables/")}


@settings(
    max_examples=W.fuzz_examples(25),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(case=corruptions())
def test_a_corrupt_record_is_skipped_or_refused_in_one_line(case, golden, tmp_path_factory):
    source, printed = golden
    record, name, kind, arg = case
    results = tmp_path_factory.mktemp("case") / "results"
    shutil.copytree(source, results)
    corrupt(results / "runs" / record / name, kind, arg)
    before = _files(results)

    rows, err = _tables(results)
    warnings = [line for line in err.splitlines() if line.strip()]
    assert rows in (printed["intact"], printed.get(record)), (case, err)
    assert len(warnings) <= 1 and all(w.startswith("warning: skipping") for w in warnings), err
    if rows != printed["intact"] and warnings:
        assert record in warnings[0]

    agent = record.split("__")[1]
    commands = [
        (
            "run",
            "--task",
            "imagenav",
            "--agent",
            agent,
            "--profile",
            "mini",
            "--skip-recorded",
            "--dry-run",
        ),
        ("runs",),
        ("sweep", "--only", "fusion", "--profile", "mini", "--dry-run"),
    ]
    if record != BLIND:  # (the blind run is a reference agent's: eval would evaluate it)
        commands.append(("eval", "--run", record, "--task", "imagenav-perturbed"))
    for argv in commands:
        code, err = _cli(results, *argv)
        lines = [line for line in err.splitlines() if line.strip()]
        assert "Traceback" not in err and code in (0, 2), (argv, code, err)
        if code == 2:
            assert len(lines) == 1 and lines[0].startswith("error: "), (argv, err)

    if record == MF:  # a resume reads everything before it writes anything
        with _env(results):
            try:
                Run.open(_cfg("mf", "dagger"), resume=True)
            except UsageError as refused:
                assert "\n" not in str(refused)
                assert _files(results) == before
            finally:
                from benchmark.core.locks import release_lock

                release_lock(results / "runs" / MF)
        return
    assert _files(results) == before
