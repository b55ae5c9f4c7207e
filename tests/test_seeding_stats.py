"""Stable seeds and the bootstrap/aggregation helpers."""

from __future__ import annotations

import itertools
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from benchmark.core.seeding import rng, stable_seed
from benchmark.report import stats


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


# --- cells over seeds and paired claims (docs/statistics.md) ---------------------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402

_binary_runs = st.lists(
    arrays(np.float64, st.integers(1, 40), elements=st.sampled_from([0.0, 1.0])),
    min_size=1,
    max_size=4,
)


@settings(max_examples=40, deadline=None)
@given(_binary_runs)
def test_hierarchical_ci_is_seeded_and_stays_within_the_data(runs):
    mean, lo, hi = stats.hierarchical_ci(runs, reps=300)
    assert stats.hierarchical_ci(runs, reps=300) == (mean, lo, hi)
    values = np.concatenate(runs)
    assert values.min() - 1e-12 <= lo <= hi <= values.max() + 1e-12
    assert mean == pytest.approx(stats.iqm([r.mean() for r in runs]))


def test_seeds_that_ran_the_same_episodes_share_one_episode_draw():
    """Three identical seeds of the same 200 episodes are one seed's worth of evidence about
    the episodes: the shared (crossed) interval is as wide as the episode bootstrap of one
    seed, where resampling each seed's episodes on its own would narrow it by ~sqrt(3)."""
    gen = np.random.default_rng(3)
    one = (gen.random(200) < 0.3).astype(float)
    three = np.stack([one, one, one])
    _, lo, hi = stats.hierarchical_ci(three, shared=True)
    _, blo, bhi = stats.bootstrap_ci(one)
    _, nlo, nhi = stats.hierarchical_ci(list(three))
    assert abs((hi - lo) - (bhi - blo)) < 0.02 and (nhi - nlo) < 0.75 * (hi - lo)
    assert all(np.isnan(stats.hierarchical_ci(np.zeros((0, 0)), shared=True)))


def test_hierarchical_ci_holds_seed_and_episode_variance():
    """One seed: the episode bootstrap's width. Seeds that disagree widen it past what
    pooling their episodes gives; it is never just the seeds' range."""
    runs = [
        np.r_[np.ones(10), np.zeros(90)],
        np.r_[np.ones(40), np.zeros(60)],
        np.r_[np.ones(25), np.zeros(75)],
    ]
    _, lo, hi = stats.hierarchical_ci(runs)
    _, plo, phi = stats.bootstrap_ci(np.concatenate(runs))
    assert hi - lo > phi - plo
    assert (lo, hi) != (0.10, 0.40) and lo < 0.25 < hi
    _, olo, ohi = stats.hierarchical_ci(runs[:1])
    _, blo, bhi = stats.bootstrap_ci(runs[0])
    assert abs((ohi - olo) - (bhi - blo)) < 0.03
    assert all(np.isnan(stats.hierarchical_ci([[]])))


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 3), st.integers(2, 30), st.integers(0, 2**16))
def test_paired_difference_is_antisymmetric_and_zero_for_equal_rows(seeds, n, seed):
    gen = np.random.default_rng(seed)
    a = (gen.random((seeds, n)) < 0.4).astype(float)
    b = (gen.random((seeds, n)) < 0.4).astype(float)
    d, e = stats.paired_difference(a, b, reps=300), stats.paired_difference(b, a, reps=300)
    assert d.diff == pytest.approx(-e.diff)
    if seeds == 1:  # the same episode draws for both orders: the interval mirrors exactly
        assert d.lo == pytest.approx(-e.hi) and d.hi == pytest.approx(-e.lo)
    assert d.lo <= d.hi
    assert 0.0 <= d.p <= 1.0 and d.paired and d.episodes == n and d.seeds == (seeds, seeds)
    same = stats.paired_difference(a[:1], a[:1], reps=300)  # one run against itself
    assert (same.diff, same.lo, same.hi, same.p) == (0.0, 0.0, 0.0, 1.0)


def test_pairing_finds_a_difference_that_unpaired_resampling_cannot():
    gen = np.random.default_rng(1)
    a = (gen.random(300) < 0.5).astype(float)
    b = a.copy()
    b[np.flatnonzero(a)[:15]] = 0.0  # B fails on 15 of A's successes, otherwise the same
    paired = stats.paired_difference([a], [b])
    unpaired = stats.unpaired_difference([a], [b])
    assert paired.diff == pytest.approx(0.05) == unpaired.diff
    assert paired.lo > 0 and paired.p < 0.01
    assert unpaired.lo < 0 < unpaired.hi and not unpaired.paired
    with pytest.raises(ValueError, match="same episodes"):
        stats.paired_difference([[1.0, 0.0]], [[1.0]])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.floats(0, 1), st.just(float("nan"))), max_size=12))
def test_holm_adjusts_upwards_keeps_order_and_skips_untested(p):
    adjusted = stats.holm(p)
    assert len(adjusted) == len(p)
    tested = [(x, y) for x, y in zip(p, adjusted, strict=True) if not np.isnan(x)]
    assert all(np.isnan(y) for x, y in zip(p, adjusted, strict=True) if np.isnan(x))
    assert all(x - 1e-12 <= y <= 1.0 for x, y in tested)
    ranked = sorted(tested)
    assert all(y1 <= y2 + 1e-12 for (_, y1), (_, y2) in itertools.pairwise(ranked))
    if len(tested) == 1:
        assert tested[0][1] == pytest.approx(tested[0][0])
