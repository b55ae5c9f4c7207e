"""The goal-prompting probe: labels, the command end to end, and its errors."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from benchmark.diagnostics.probe import _labels


@pytest.mark.parametrize(
    ("goal", "yaw", "bearing"),
    [
        ((1.0, 0.0), 0.0, 0),
        ((0.0, -1.0), 0.0, 2),
        ((-1.0, 0.0), 0.0, 4),
        ((0.0, 1.0), 0.0, 6),
        ((0.0, -1.0), math.pi / 2, 0),
        ((1.0, -1.0), 0.0, 1),
    ],
)
def test_bearing_bins_follow_miniworld_heading(goal, yaw, bearing):
    # MiniWorld: at yaw 0 a step moves +x; at yaw pi/2 it moves -z (left turns add yaw)
    assert _labels((0.0, 0.0), yaw, goal, 2.5) == (bearing, 2, 0)
    assert _labels((0.0, 0.0), yaw, goal, 0.4)[1:] == (0, 1)


def test_probe_command_writes_a_row_per_agent(cli, results_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))
    args = ("probe", "--pairs", "24", "--val-pairs", "12", "--epochs", "1", "--no-progress")
    code, _, err = cli(*args, "--agent", "ef", "--agent", "baseline")
    assert code == 0, err
    table = pd.read_csv(results_dir / "probe" / "rooms-64px" / "probe.csv")
    assert list(table["agent"]) == ["ef", "baseline"] and (table["val_pairs"] == 12).all()
    for head in ("bearing", "distance", "stop"):
        assert table[f"{head}_acc"].between(0, 1).all()
    code, _, _ = cli(*args, "--agent", "ef")  # probing again replaces the row, keeps others
    assert code == 0
    again = pd.read_csv(results_dir / "probe" / "rooms-64px" / "probe.csv")
    assert sorted(again["agent"]) == ["baseline", "ef"]
    code, _, err = cli(*args, "--agent", "blind")
    assert code == 2 and "reference agent" in err
    code, _, err = cli("probe", "--agent", "ef", "--pairs", "0")
    assert code == 2 and "--pairs: must be >= 1, got 0" in err
