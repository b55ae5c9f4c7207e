"""Stable seeds and the bootstrap/aggregation helpers."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from benchmark import stats
from benchmark.core.seeding import rng, stable_seed


def test_stable_seed_is_stable_across_processes():
    code = "from benchmark.core.seeding import stable_seed; print(stable_seed('houses', 'val', 3))"
    outs = {
        subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            check=True,
            env={"PYTHONHASHSEED": str(s), "PATH": ""},
        ).stdout.strip()
        for s in (1, 2)
    }
    assert outs == {str(stable_seed("houses", "val", 3))}


def test_stable_seed_distinguishes_types_and_order():
    assert stable_seed("a", 1) != stable_seed("a", "1")
    assert stable_seed("a", "b") != stable_seed("b", "a")
    assert 0 <= stable_seed("x") < 2**63
    assert rng("x", 1).integers(1 << 30) == rng("x", 1).integers(1 << 30)


def test_bootstrap_ci_brackets_mean_and_is_deterministic():
    x = np.r_[np.ones(30), np.zeros(70)]
    mean, lo, hi = stats.bootstrap_ci(x, seed=3)
    assert mean == pytest.approx(0.3)
    assert lo < 0.3 < hi and lo > 0.18 and hi < 0.42
    assert stats.bootstrap_ci(x, seed=3) == (mean, lo, hi)
    assert all(np.isnan(v) for v in stats.bootstrap_ci([]))


def test_aggregate_rows_per_difficulty_and_all():
    df = pd.DataFrame(
        {
            "dataset": ["houses"] * 4,
            "split": ["val"] * 4,
            "difficulty": ["hard", "easy", "easy", "hard"],
            "success": [0.0, 1.0, 1.0, 0.0],
            "spl": [0.0, 0.5, 1.0, 0.0],
        }
    )
    out = stats.aggregate(df, metrics=("success", "spl"))
    assert list(out["difficulty"]) == ["easy", "hard", "all"]
    assert list(out["episodes"]) == [2, 2, 4]
    assert list(out["success"]) == [1.0, 0.0, 0.5]
    assert out.loc[0, "spl"] == 0.75
    with pytest.raises(ValueError, match="lacks columns"):
        stats.aggregate(df, metrics=("soft_spl",))


def test_format_ci():
    assert stats.format_ci(0.904, 0.881, 0.925) == "90.4 [88.1, 92.5]"
    assert stats.format_ci(float("nan"), 0, 0) == "-"


@pytest.mark.parametrize("scores", [[1, 2, 3, 4, 5, 6, 7, 8], [3, 1, 2, 9, 4], [0.2], [5, 5]])
def test_iqm_is_the_25_percent_trimmed_mean(scores):
    scipy_stats = pytest.importorskip("scipy.stats")
    assert stats.iqm(scores) == pytest.approx(scipy_stats.trim_mean(scores, 0.25))


def test_iqm_ci_resamples_runs_within_each_task():
    runs = np.array([[0.1, 0.9], [0.2, 0.8], [0.3, 0.7], [0.9, 0.1]])  # 4 runs x 2 tasks
    mean, lo, hi = stats.iqm_ci(runs, reps=500)
    assert mean == pytest.approx(stats.iqm(runs)) and lo <= mean <= hi
    assert stats.iqm_ci(runs, reps=500) == (mean, lo, hi)  # seeded
    # runs are resampled within each task, not as whole rows: rows (0, 1) and (1, 0) have
    # the same mean, so resampling rows would give a zero-width interval
    _, lo2, hi2 = stats.iqm_ci(np.array([[0.0, 1.0], [1.0, 0.0]]), reps=500)
    assert lo2 < 0.5 < hi2
    same = stats.iqm_ci(np.full((3, 1), 0.4), reps=200)
    assert same == pytest.approx((0.4, 0.4, 0.4))  # no spread across runs, no interval
    assert all(np.isnan(stats.iqm_ci(np.zeros((0, 1)))))
