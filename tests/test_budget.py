"""``benchmark budget``: SR against labelled frames, the fitted slope and its extrapolation."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from benchmark import budget
from benchmark.core.errors import UsageError


def _record(root, name, frames, successes, seed=0):
    """A minimal finished imitation run record: demos + one DAgger round of ``frames``."""
    path = root / name
    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({"agent": "ef", "seed": seed}))
    (path / "meta.json").write_text(
        json.dumps(
            {"started": "2026-12-18T00:00:00+00:00", "finished": "2026-12-18T00:10:00+00:00"}
        )
    )
    pd.DataFrame([{"stage": "record-demos", "frames": frames * 0.8},
                  {"stage": "bc", "frames": 999_999},  # a fit's frames are not the budget
                  {"stage": "record-dagger1", "frames": frames * 0.2}]).to_csv(
        path / "curve.csv", index=False)  # fmt: skip
    rows = []
    for ds, sr in successes.items():
        n = 100
        wins = np.zeros(n)
        wins[: round(sr * n)] = 1
        rows += [{"dataset": ds, "split": "val", "control": "", "success": w} for w in wins]
        rows += [{"dataset": ds, "split": "val", "control": "shuffled-goal", "success": 1.0}
                 for _ in range(n)]  # fmt: skip
    pd.DataFrame(rows).to_parquet(path / "episodes.parquet")
    return path


def test_slope_per_doubling_and_the_budget_it_extrapolates_to(tmp_path):
    runs = [_record(tmp_path, f"r{k}", 10_000 * 2**k, {"rooms": 0.1 + 0.05 * k, "houses": 0.2})
            for k in range(3)]  # fmt: skip
    points, fits = budget.report(runs, {"rooms/val": 40.0})
    assert len(points) == 6 and set(points["frames"]) == {10_000, 20_000, 40_000}
    # controls are not the agent's SR (every shuffled-goal episode above succeeds)
    assert points.loc[points["split"] == "rooms/val", "sr"].round(6).tolist() == [10, 15, 20]
    rooms = fits.set_index("split").loc["rooms/val"]
    assert rooms["slope_per_doubling"] == pytest.approx(5.0)
    assert rooms["slope_lo"] > 0
    # 20% at 40k frames, +5 per doubling: 40% needs 4 more doublings
    assert rooms["frames_at_target"] == pytest.approx(40_000 * 16)
    assert rooms["x_largest_budget"] == pytest.approx(16)
    houses = fits.set_index("split").loc["houses/val"]
    assert houses["slope_per_doubling"] == pytest.approx(0.0, abs=1e-9)
    assert math.isnan(houses["frames_at_target"])  # no target given, and a flat slope
    assert budget.extrapolate(0.0, 0.0, 40.0) == math.inf


def test_the_figure_and_the_command(tmp_path, monkeypatch, capsys):
    from benchmark.cli import main

    runs = [_record(tmp_path, f"r{k}", 5_000 * 2**k, {"rooms": 0.05 + 0.1 * k}) for k in range(2)]
    blind = _record(tmp_path, "blind", 1, {"rooms": 0.07})
    out = tmp_path / "out"
    argv = [a for r in runs for a in ("--run", str(r))]
    code = main(["budget", *argv, "--target", "rooms/val=40", "--blind", str(blind),
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    assert {p.name for p in out.iterdir()} == {"budget.md", "budget.png", "points.csv",
                                               "fits.csv"}  # fmt: skip
    assert (out / "budget.png").stat().st_size > 10_000
    assert "pts / doubling" not in (out / "budget.md").read_text()  # the figure's legend only
    assert "slope_per_doubling" in capsys.readouterr().out


def test_bad_inputs_are_one_line_errors(tmp_path):
    from benchmark.cli import main

    same = [_record(tmp_path, f"s{k}", 10_000, {"rooms": 0.1}, seed=k) for k in range(2)]
    with pytest.raises(UsageError, match="one budget between them"):
        budget.report(same, {})
    not_a_run = tmp_path / "empty"
    not_a_run.mkdir()
    with pytest.raises(UsageError, match="not a finished run record"):
        budget.report([not_a_run, same[0]], {})
    assert main(["budget", "--run", str(tmp_path / "nowhere"), "--run", str(same[0])]) == 2
    with pytest.raises(SystemExit) as exit_:
        main(["budget", "--run", str(same[0]), "--target", "rooms/val=140"])
    assert exit_.value.code == 2
    other = _record(tmp_path, "o", 20_000, {"rooms": 0.2})
    assert main(["budget", "--run", str(same[0]), "--run", str(other), "--target",
                 "houses/val=25", "--out", str(tmp_path / "o2")]) == 2  # fmt: skip
    assert not (tmp_path / "o2").exists()  # nothing written on a bad target
