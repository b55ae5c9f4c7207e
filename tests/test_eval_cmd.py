"""``benchmark eval``: a trained run evaluated on another task/split without retraining."""

from __future__ import annotations

import json

import gymnasium
import pandas as pd
import pytest
from gymnasium import spaces

from benchmark.core.registry import TASKS, TaskSpec
from tests.conftest import TOY_TRAINED as TOY
from tests.support.toy_tasks import ToyGoalEnv

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out


class WideToyEnv(ToyGoalEnv):
    """The toy task with one more action: a policy of the toy task cannot act in it."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.action_space = spaces.Discrete(5)


def _toy_run(agent: str, *trainer: str) -> str:
    """The id of the toy run ``run --task toy --agent AGENT [--trainer T] TOY`` records."""
    from tests.support.toy_tasks import register_toy
    from tests.support.workspace import run_id_of

    register_toy()
    return run_id_of("--task", "toy", "--agent", agent, *trainer, *TOY)


def test_eval_records_a_new_split_pointing_at_the_run(trained, cli, results_dir):
    before = {p: p.read_bytes() for p in trained.iterdir() if p.is_file()}
    code, _, err = cli(
        "eval",
        "--run",
        trained.name,
        "--set",
        "eval.splits=toy/test",
        "--set",
        "eval.episodes_per_difficulty=5",
        "--no-progress",
    )
    assert code == 0, err
    # its eval.episodes_per_difficulty is not the run's: an evaluation of its own name
    (record,) = (results_dir / "evals").glob(f"{trained.name}__on__toy__toy-test__set-*")
    summary = json.loads((record / "summary.json").read_text())
    assert summary["overrides"]["eval.episodes_per_difficulty"] == 5  # beside the run's own
    assert summary["source"]["run"] == trained.name and summary["agent"] == "ef"
    assert len(summary["source"]["checkpoint_sha256"]) == 64
    episodes = pd.read_parquet(record / "episodes.parquet")
    assert set(episodes["split"]) == {"test"} and len(episodes) == 5
    assert json.loads((record / "config.json").read_text())["eval"]["splits"] == ["toy/test"]
    assert {p: p.read_bytes() for p in trained.iterdir() if p.is_file()} == before  # untouched
    # the tables read it beside the runs, with the training run named
    from benchmark.report.loading import load_runs

    rows = load_runs()
    evals = rows[rows["split"] == "test"]
    assert len(evals) == 5 and set(evals["run_source"]) == {trained.name}
    # a second time: refused without --overwrite, the record kept
    code, _, err = cli(
        "eval",
        "--run",
        str(trained),
        "--set",
        "eval.splits=toy/test",
        "--set",
        "eval.episodes_per_difficulty=5",
    )
    assert code == 2 and "already recorded" in err and (record / "summary.json").exists()
    # the run's own evaluation settings on toy/test: another record, the tables' one
    code, _, err = cli(
        "eval", "--run", trained.name, "--set", "eval.splits=toy/test", "--no-progress"
    )
    plain = results_dir / "evals" / f"{trained.name}__on__toy__toy-test"
    assert code == 0 and (plain / "summary.json").exists(), err
    # another record over the same split would be counted twice by the tables: refused
    code, _, err = cli("eval", "--run", trained.name, "--set", "eval.splits=toy/test,toy/x")
    assert code == 2 and "already has toy episodes on toy/test" in err
    # an evaluation record is not a run
    code, _, err = cli("eval", "--run", str(record))
    assert code == 2 and "is an evaluation record, not a run" in err


def test_same_record_twice_with_overwrite_gives_the_same_rows(trained, cli, results_dir):
    record = results_dir / "evals" / f"{trained.name}__on__toy__toy-other"
    rows = []
    for extra in ((), ("--overwrite",)):
        code, _, err = cli(
            "eval", "--run", trained.name, "--set", "eval.splits=toy/other", "--no-progress", *extra
        )
        assert code == 0, err
        rows.append(pd.read_parquet(record / "episodes.parquet"))
    pd.testing.assert_frame_equal(rows[0], rows[1])
    assert len(list((results_dir / "evals" / ".replaced").iterdir())) == 1  # the old record
    kept = (record / "episodes.parquet").read_bytes()
    code, out, _ = cli(
        "eval", "--run", trained.name, "--set", "eval.splits=toy/other", "--skip-recorded"
    )
    assert code == 0 and "already recorded; not rerun" in out
    assert (record / "episodes.parquet").read_bytes() == kept


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--run", "nope"), "no run 'nope'"),
        (("--set", "il.lr=1"), "benchmark eval changes eval.* settings (and the device) only"),
        (("--set", "eval.nope=1"), "unknown --set key 'eval.nope'"),
        ((), "already has toy episodes on toy/val (its own record"),
        (("--task", "nope"), "unknown task 'nope'"),
        (("--task", "toy-wide", "--set", "eval.splits=toy/val"), "action space Discrete(4)"),
    ],
)
def test_bad_inputs_are_one_line_and_write_nothing(trained, cli, results_dir, args, message):
    if "toy-wide" in args:
        gymnasium.register("fgbench-test/ToyWide-v0", entry_point="tests.test_eval_cmd:WideToyEnv")
        TASKS.register(
            TaskSpec(
                "toy-wide",
                "tests.test_eval_cmd:WideToyEnv",
                "test",
                "fgbench-test/ToyWide-v0",
                "none",
                eval_splits=(("toy", "val"),),
                env_config="tests.support.toy_tasks:ToyEnvConfig",
            )
        )
    try:
        run = [] if args[:1] == ("--run",) else ["--run", trained.name]
        code, _, err = cli("eval", *run, *args)
    finally:
        TASKS._specs.pop("toy-wide", None)
        gymnasium.registry.pop("fgbench-test/ToyWide-v0", None)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (results_dir / "evals").exists() or not any((results_dir / "evals").iterdir())


def test_a_reference_run_is_rebuilt_and_an_unfinished_run_refused(toy_task, cli, results_dir):
    code, _, err = cli("run", "--task", "toy", "--agent", "oracle", *TOY)
    assert code == 0, err
    oracle = _toy_run("oracle")
    code, _, err = cli("eval", "--run", oracle, "--set", "eval.splits=toy/test", "--no-progress")
    assert code == 0, err
    record = results_dir / "evals" / f"{oracle}__on__toy__toy-test"
    summary = json.loads((record / "summary.json").read_text())
    assert summary["source"]["checkpoint_sha256"] is None
    assert pd.read_parquet(record / "episodes.parquet")["success"].eq(1.0).all()  # the oracle
    unfinished = results_dir / "runs" / "toy__ef__bc__smoke__seed1"
    unfinished.mkdir()
    code, _, err = cli("eval", "--run", str(unfinished))
    assert code == 2 and "is not finished" in err


def test_retraining_the_run_makes_its_records_stale(trained, cli, results_dir, monkeypatch):
    """A record of a run that was retrained since is skipped by the tables (a warning) and
    redone by --skip-recorded; a direct run of the target task never fills a row that
    reads evaluation records (Row.trained_on), nor the other way round."""
    from benchmark.report import model as table_model
    from benchmark.report.loading import load_runs
    from benchmark.report.model import Row, select

    # the toy run is trained by BC, not the toy task's default trainer (PPO), which the
    # tables read (test_tables.py); here the rows' trained_on rule is under test
    monkeypatch.setattr(table_model, "profile_trainer", lambda profile, task: None)

    code, _, err = cli(
        "eval", "--run", trained.name, "--set", "eval.splits=toy/other", "--no-progress"
    )
    assert code == 0, err
    rows = load_runs()
    assert len(select(rows, Row("e", None, "toy", "ef", "", "toy"), ("toy/other",), None)) == 3
    assert len(select(rows, Row("e", None, "toy", "ef", "", "other"), ("toy/other",), None)) == 0
    assert len(select(rows, Row("e", None, "toy", "ef"), ("toy/other",), None)) == 3
    meta = json.loads((trained / "meta.json").read_text())
    (trained / "meta.json").write_text(json.dumps({**meta, "started": "2030-01-01T00:00:00"}))
    stale = load_runs()
    assert not (stale["split"] == "other").any()
    code, out, err = cli(
        "eval",
        "--run",
        trained.name,
        "--set",
        "eval.splits=toy/other",
        "--skip-recorded",
        "--no-progress",
    )
    assert code == 0 and "is redone: its run was retrained since" in out, err
    assert (load_runs()["split"] == "other").sum() == 3


@pytest.mark.parametrize("broken", ["summary.json", "meta.json", "checkpoint.pt"])
def test_a_corrupt_source_file_is_one_line(trained, cli, results_dir, broken):
    (trained / broken).write_bytes(b"\xff{")
    code, _, err = cli("eval", "--run", trained.name, "--set", "eval.splits=toy/test")
    assert code == 2 and len(err.strip().splitlines()) == 1 and broken in err, err
    assert not (results_dir / "evals").exists() or not any((results_dir / "evals").iterdir())


def test_no_results_dir_is_one_line(cli, tmp_path, monkeypatch):
    monkeypatch.setenv("FGBENCH_RESULTS", str(tmp_path / "nothing"))
    code, _, err = cli("eval", "--run", "nope")
    assert code == 2 and "no run 'nope'" in err


def test_the_target_tasks_own_eval_settings_apply():
    """A mini ImageNav run evaluated on instance-imagenav uses that task's splits (houses
    only: its houses need several rooms), unless --set says otherwise; on another ImageNav
    task it keeps its own splits."""
    from benchmark.commands.eval_cmd import eval_config
    from benchmark.diagnostics.speed_rates import mini_config

    src = mini_config("imagenav", "ef")
    assert src.eval.splits == ("rooms/val", "houses/val")
    assert eval_config(src, "instance-imagenav", []).eval.splits == ("houses/val",)
    assert eval_config(src, "imagenav-perturbed", []).eval.splits == src.eval.splits
    picked = eval_config(src, "instance-imagenav", ["eval.splits=houses-novel/val"])
    assert picked.eval.splits == ("houses-novel/val",)
    # The run's training dataset (one-room `rooms`) is not instance ImageNav's to use, but
    # an evaluation does not train: only a run is refused for it.
    from benchmark.core.errors import UsageError
    from benchmark.core.registry import TASKS
    from benchmark.validation import check_values

    cfg = eval_config(src, "instance-imagenav", [])
    check_values(cfg, TASKS.get("instance-imagenav"), training=False)
    with pytest.raises(UsageError, match=r"env\.train_dataset"):
        check_values(cfg, TASKS.get("instance-imagenav"))
