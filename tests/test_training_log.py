"""Training curves mirrored into TensorBoard (benchmark/core/training_log.py)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from benchmark.core import config as c
from benchmark.core import training_log
from benchmark.core.runs import Run, profile_config


def _scalars(run_dir):
    acc = EventAccumulator(str(run_dir / training_log.TB_DIR))
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_every_curve_row_reaches_tensorboard(results_dir):
    run = Run.open(profile_config(c.RunConfig(task="imagenav", agent="ef", profile="smoke")))
    run.append_curve({"stage": "bc", "epoch": 1, "val_acc": 0.25, "train_loss": 1.5})
    run.append_curve({"stage": "bc", "epoch": 2, "val_acc": 0.5, "train_loss": float("nan")})
    run.append_curve({"stage": "record-dagger1", "episodes": 10, "success_rate": 0.1})
    training_log.close()
    tags = _scalars(run.path)
    assert tags["bc/val_acc"] == [(0, 0.25), (1, 0.5)]  # x: the row's index in curve.csv
    assert tags["bc/train_loss"] == [(0, 1.5)]  # NaN is left out
    assert tags["record-dagger1/success_rate"][0][0] == 2


def test_ppo_rows_are_logged_by_environment_step(results_dir):
    run = Run.open(profile_config(c.RunConfig(task="imagenav", agent="ef", profile="smoke")))
    for update in (1, 2):
        run.append_curve({"step": 256 * update, "update": update, "loss_total": 1.0 / update})
    training_log.close()
    assert [s for s, _ in _scalars(run.path)["ppo/loss_total"]] == [256, 512]


@settings(max_examples=50, deadline=None)
@given(
    st.dictionaries(
        st.text(min_size=1, max_size=8),
        st.one_of(st.floats(), st.integers(), st.text(max_size=4), st.booleans(), st.none()),
        max_size=6,
    )
)
def test_only_finite_numbers_become_scalars(row):
    out = training_log.scalars(row)
    assert all(math.isfinite(v) for v in out.values())
    assert all("/" in tag for tag in out)
    assert len(out) <= len(row)


def test_wandb_without_the_package_warns_and_logs_nothing_else(tmp_path, monkeypatch):
    pytest.importorskip("tensorboard")
    monkeypatch.setenv("FGBENCH_WANDB", "1")
    monkeypatch.setitem(__import__("sys").modules, "wandb", None)  # not installed
    monkeypatch.setattr(training_log, "_WANDB", {})
    with pytest.warns(UserWarning, match="wandb is not installed"):
        training_log.log_row(tmp_path, {"stage": "bc", "val_acc": 0.5}, 0, "r")
    training_log.close()
    assert (tmp_path / training_log.TB_DIR).is_dir()
