"""``benchmark budget``: SR against labelled frames, the fitted slope and its extrapolation."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from benchmark.core.errors import UsageError
from benchmark.diagnostics import budget


def _record(root, name, frames, successes, seed=0, agent="ef", demos_row=True, n=100):
    """A minimal finished imitation run record: demos + one DAgger round of ``frames``."""
    path = root / name
    path.mkdir(parents=True)
    cfg = {
        "task": "imagenav",
        "agent": agent,
        "trainer": "dagger",
        "profile": "mini",
        "seed": seed,
        "il": {"demos": int(frames)},
    }
    (path / "config.json").write_text(json.dumps(cfg))
    (path / "meta.json").write_text(
        json.dumps(
            {"started": "2026-12-18T00:00:00+00:00", "finished": "2026-12-18T00:10:00+00:00"}
        )
    )
    rows = [{"stage": "record-demos", "frames": frames * 0.8}] if demos_row else []
    rows += [
        {"stage": "bc", "frames": 999_999},  # a fit's frames are not the budget
        {"stage": "record-dagger1", "frames": frames * 0.2},
    ]
    pd.DataFrame(rows).to_csv(path / "curve.csv", index=False)
    rows = []
    for ds, sr in successes.items():
        wins = np.zeros(n)
        wins[: round(sr * n)] = 1
        rows += [{"dataset": ds, "split": "val", "control": "", "success": w} for w in wins]
        rows += [
            {"dataset": ds, "split": "val", "control": "shuffled-goal", "success": 1.0}
            for _ in range(n)
        ]
    pd.DataFrame(rows).to_parquet(path / "episodes.parquet")
    return path


def test_slope_per_doubling_and_the_budget_it_extrapolates_to(tmp_path):
    # 1,000 episodes per run: the slope's interval (about +-1.6 points per doubling) excludes
    # 0 by a wide margin; with 100 its lower end sat at ~0 and its sign was float noise
    runs = [
        _record(tmp_path, f"r{k}", 10_000 * 2**k, {"rooms": 0.1 + 0.05 * k, "houses": 0.2}, n=1000)
        for k in range(3)
    ]
    points, fits = budget.report(runs, {"rooms/val": 40.0})
    assert len(points) == 6 and set(points["frames"]) == {10_000, 20_000, 40_000}
    assert set(points["episodes"]) == {1000}
    # controls are not the agent's SR (every shuffled-goal episode above succeeds)
    assert points.loc[points["split"] == "rooms/val", "sr"].round(6).tolist() == [10, 15, 20]
    rooms = fits.set_index("split").loc["rooms/val"]
    assert rooms["slope_per_doubling"] == pytest.approx(5.0)
    assert 2.0 < rooms["slope_lo"] < 5.0 < rooms["slope_hi"] < 8.0
    # 20% at 40k frames, +5 per doubling: 40% needs 4 more doublings
    assert rooms["frames_at_target"] == pytest.approx(40_000 * 16)
    assert rooms["x_largest_budget"] == pytest.approx(16)
    houses = fits.set_index("split").loc["houses/val"]
    assert houses["slope_per_doubling"] == pytest.approx(0.0, abs=1e-9)
    assert math.isnan(houses["frames_at_target"])  # no target given, and a flat slope
    assert budget.extrapolate(0.0, 0.0, 40.0) == math.inf


def test_seeds_widen_the_slope_interval_and_shared_demos_are_counted(tmp_path, monkeypatch):
    # two seeds per budget that disagree: the interval must cover the seeds' spread
    one = [_record(tmp_path, f"a{k}", 10_000 * 4**k, {"rooms": 0.1 + 0.3 * k}) for k in (0, 1)]
    two = one + [
        _record(tmp_path, f"b{k}", 10_000 * 4**k, {"rooms": 0.4 - 0.3 * k}, seed=1) for k in (0, 1)
    ]
    _, fit_one = budget.report(one, {})
    _, fit_two = budget.report(two, {})
    assert fit_two["min_seeds_per_budget"].iloc[0] == 2
    assert fit_two["slope_lo"].iloc[0] < 0 < fit_one["slope_lo"].iloc[0]
    # a run that loaded demos another run recorded: their frames come from the demo set
    monkeypatch.setenv("FGBENCH_DATA", str(tmp_path / "data"))
    shared = _record(tmp_path, "shared", 10_000, {"rooms": 0.1}, demos_row=False)
    (shared / "imitation.json").write_text(json.dumps({"demo_key": "k"}))
    with pytest.raises(UsageError, match="recorded by another run"):
        budget.record(shared)
    (tmp_path / "data" / "imitation" / "demos" / "k").mkdir(parents=True)
    (tmp_path / "data" / "imitation" / "demos" / "k" / "complete.json").write_text(
        '{"frames": 8000}'
    )
    assert budget.record(shared)["frames"] == 10_000


def test_the_figure_and_the_command(tmp_path, monkeypatch, capsys):
    from benchmark.cli import main

    runs = [_record(tmp_path, f"r{k}", 5_000 * 2**k, {"rooms": 0.05 + 0.1 * k}) for k in range(2)]
    blind = _record(tmp_path, "blind", 1, {"rooms": 0.07})
    out = tmp_path / "out"
    argv = [a for r in runs for a in ("--run", str(r))]
    code = main(
        ["budget", *argv, "--target", "rooms/val=40", "--blind", str(blind), "--out", str(out)]
    )
    assert code == 0
    assert {p.name for p in out.iterdir()} == {"budget.md", "budget.png", "points.csv", "fits.csv"}
    assert (out / "budget.png").stat().st_size > 10_000
    assert "pts / doubling" not in (out / "budget.md").read_text()  # the figure's legend only
    assert "slope_per_doubling" in capsys.readouterr().out


def test_bad_inputs_are_one_line_errors(tmp_path):
    from benchmark.cli import main

    same = [_record(tmp_path, f"s{k}", 10_000, {"rooms": 0.1}, seed=k) for k in range(2)]
    with pytest.raises(UsageError, match="rooms/val episodes come from one budget"):
        budget.report(same, {})
    not_a_run = tmp_path / "empty"
    not_a_run.mkdir()
    with pytest.raises(UsageError, match="not a finished run record"):
        budget.report([not_a_run, same[0]], {})
    sf = _record(tmp_path, "sf", 20_000, {"rooms": 0.1}, agent="sf")
    with pytest.raises(UsageError, match=r"not the recipe of .*agent: 'sf' vs 'ef'"):
        budget.report([same[0], sf], {})
    elsewhere = _record(tmp_path, "h", 20_000, {"houses": 0.1})  # another split only
    with pytest.raises(UsageError, match="houses/val episodes come from one budget"):
        budget.report([same[0], elsewhere], {})
    assert budget.extrapolate(0.0, 1e-300, 40.0) == math.inf
    assert main(["budget", "--run", str(tmp_path / "nowhere"), "--run", str(same[0])]) == 2
    with pytest.raises(SystemExit) as exit_:
        main(["budget", "--run", str(same[0]), "--target", "rooms/val=140"])
    assert exit_.value.code == 2
    other = _record(tmp_path, "o", 20_000, {"rooms": 0.2})
    assert (
        main(
            [
                "budget",
                "--run",
                str(same[0]),
                "--run",
                str(other),
                "--target",
                "houses/val=25",
                "--out",
                str(tmp_path / "o2"),
            ]
        )
        == 2
    )
    assert not (tmp_path / "o2").exists()  # nothing written on a bad target
