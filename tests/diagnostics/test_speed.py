"""``benchmark speed`` (benchmark/diagnostics/speed.py, benchmark/diagnostics/speed_rates.py):
the table and CSV of its smallest path, its one-line error for an unknown figure, and the
steady-rate arithmetic of ``Ticks``."""

from __future__ import annotations

import dataclasses
import time

import pandas as pd
import pytest

from benchmark.diagnostics import speed, speed_rates
from tests.test_cli import assert_one_line_error


def test_speed_env_only_prints_and_writes_the_table(cli, results_dir, monkeypatch):
    monkeypatch.setattr(speed, "QUICK", dataclasses.replace(speed.QUICK, env_steps=40))
    code, out, err = cli("speed", "--quick", "--only", "env", "--threads", "1", "--no-progress")
    assert code == 0, err
    header = next(line for line in out.splitlines() if line.startswith("| name"))
    for column in ("rate", "unit", "limit", "ratio", "overhead_s"):
        assert f" {column} " in header
    assert "CPUs" in out and "torch threads" in out
    assert not (results_dir / "speed" / "speed.csv").exists()  # a part never replaces it
    data = pd.read_csv(results_dir / "speed" / "speed-env.csv")
    assert list(data.columns[:8]) == [
        "name",
        "rate",
        "unit",
        "limit",
        "limit_of",
        "ratio",
        "overhead_s",
        "note",
    ]
    assert {"cpus", "torch_threads"} <= set(data.columns)
    assert list(data["name"]) == ["env 64px", "env 128px"]
    assert (data["rate"] > 0).all() and (data["unit"] == "steps/s").all()
    assert (data["torch_threads"] == 1).all() and (data["cpus"] >= 1).all()
    assert "| env 64px" in (results_dir / "speed" / "speed-env.md").read_text()


def test_speed_unknown_figure_is_one_line_exit_2(cli, results_dir):
    code, out, err = cli("speed", "--only", "env", "nonsense")
    assert_one_line_error(code, out, err, "'nonsense'", *speed.FIGURES)
    assert not (results_dir / "speed").exists()


def test_ticks_rate_starts_once_every_worker_has_reported():
    ticks = speed_rates.Ticks()
    ticks.start = time.perf_counter() - 3.0  # made 3 s ago
    for t, frames in ((1.0, 10), (1.1, 20), (2.0, 30), (2.1, 40)):
        ticks.marks.append((t, frames))
    rate, overhead = ticks.steady(workers=2)
    assert rate == pytest.approx(20.0)  # (40 - 20) frames in (2.1 - 1.1) s
    assert overhead == pytest.approx(3.0 - 40 / 20.0, abs=0.1)
    with pytest.raises(ValueError, match="too few"):
        speed_rates.Ticks().steady(workers=1)


def test_the_matcher_table_reads_the_speed_record(tmp_path):
    """Supp. Table 1: ours from the matchers rows, the paper's beside them, a verdict."""
    import shutil

    from benchmark.core.runs import REPO_ROOT
    from benchmark.diagnostics import speed_table

    (tmp_path / "paper").mkdir()
    shutil.copy(REPO_ROOT / "results" / "paper" / "supp_matching_speed.csv", tmp_path / "paper")
    speed_table.build(tmp_path, tmp_path / "tables")
    text = (tmp_path / "tables" / "supp_matching_speed.md").read_text()
    assert "not run" in text and "untested" in text
    (tmp_path / "speed").mkdir()
    pd.DataFrame({"name": ["ppo sf", "ppo sf:torch"], "rate": [10.0, 30.0], "cpus": [2, 2]}).to_csv(
        tmp_path / "speed" / "speed-matchers.csv", index=False
    )
    speed_table.build(tmp_path, tmp_path / "tables")
    text = (tmp_path / "tables" / "supp_matching_speed.md").read_text()
    assert (
        "| 10.0" in text
        and "| 30.0" in text
        and ": agree (ours: batched / per-image = 3.00" in text
    )
