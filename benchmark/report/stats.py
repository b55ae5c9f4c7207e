"""Statistics for results: bootstrap intervals, paired comparisons, per-difficulty aggregates.

Pure functions over plain arrays and DataFrames (the method: docs/statistics.md). A run's
summary (``benchmark/reporting.py``) gives the mean of its episodes with a seeded
percentile bootstrap CI over them (:func:`bootstrap_ci`). A table cell gives the
interquartile mean (IQM) of its seeds' means, as Agarwal et al. (NeurIPS 2021) recommend
for few-run deep RL, with a *hierarchical* bootstrap CI (:func:`hierarchical_ci`: seeds
resampled, then each resampled seed's episodes; Saravanan et al. 2020), so that a cell's
interval holds both the seed and the episode variance and is never the seed range. A
claim compares two rows by the paired hierarchical bootstrap of their per-episode
difference on the episodes they share (:func:`paired_difference`), or, where they share
none, by independent resamples (:func:`unpaired_difference`); :func:`holm` corrects a
table's claims for multiple comparisons. ``rliable.metrics.aggregate_iqm`` is scipy's 25%
trimmed mean, computed here the same way; :func:`iqm_ci` is rliable's stratified bootstrap
over runs (``rliable.library`` cannot run beside pandas 3: its ``arch`` dependency fails
to import).

Example:
    >>> mean, lo, hi = bootstrap_ci([1, 1, 1, 1])
    >>> (mean, lo, hi)
    (1.0, 1.0, 1.0)
    >>> d = paired_difference([[1, 1, 0, 1]], [[0, 1, 0, 1]], reps=500)
    >>> (d.diff, d.lo <= d.diff <= d.hi, d.paired)
    (0.25, True, True)
    >>> holm([0.01, 0.04, 0.03])
    [0.03, 0.06, 0.06]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from benchmark.core.seeding import rng

DEFAULT_METRICS = ("success", "spl", "soft_spl")
#: Two rows whose difference's 95% interval lies within +-this (the metric's own unit:
#: 2 points of SR) are called equal: a claim that one beats the other then disagrees.
EQUIVALENCE_MARGIN = 0.02


def bootstrap_ci(
    values: Sequence[float] | np.ndarray,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """Mean and percentile-bootstrap CI of the mean; NaNs for an empty sample."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    gen = rng("bootstrap", seed, x.size)
    means = x[gen.integers(0, x.size, size=(reps, x.size))].mean(axis=1)
    tail = (1.0 - confidence) / 2.0 * 100.0
    lo, hi = np.percentile(means, [tail, 100.0 - tail])
    return float(x.mean()), float(lo), float(hi)


def balanced_accuracy(pred: np.ndarray, label: np.ndarray) -> float:
    """The mean over the classes present in ``label`` of their recall: answering one class
    always scores 1 / (classes present), however unbalanced the labels.

    >>> balanced_accuracy(np.array([0, 0, 0, 0]), np.array([0, 0, 0, 1]))
    0.5
    >>> balanced_accuracy(np.array([0, 1, 1, 1]), np.array([0, 0, 1, 1]))
    0.75
    """
    classes = np.unique(label)
    return float(np.mean([(pred[label == c] == c).mean() for c in classes]))


def grouped_bootstrap(
    stat,
    groups: np.ndarray,
    *,
    reps: int = 1000,
    seed: int = 0,
    confidence: float = 0.95,
    stream: str = "grouped-bootstrap",
) -> tuple[float, float, float]:
    """``stat(index)`` over every item and its percentile interval, resampling whole
    groups with replacement (items that share a cause, e.g. a goal's views, stay together);
    ``stream`` names the seeded random stream.

    >>> x = np.arange(8.0)
    >>> value, lo, hi = grouped_bootstrap(lambda i: x[i].mean(), np.arange(8) // 2)
    >>> value, lo <= value <= hi
    (3.5, True)
    """
    _, inverse = np.unique(groups, return_inverse=True)
    members = [np.flatnonzero(inverse == g) for g in range(inverse.max() + 1)]
    picks = rng(stream, seed, len(members)).integers(0, len(members), size=(reps, len(members)))
    draws = [stat(np.concatenate([members[i] for i in row])) for row in picks]
    lo, hi = np.percentile(draws, [_tail(confidence), 100.0 - _tail(confidence)])
    return float(stat(np.arange(len(groups)))), float(lo), float(hi)


def iqm(scores: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean: the mean after cutting ``int(0.25 n)`` scores from each end
    (``scipy.stats.trim_mean(x, 0.25)``, rliable's ``aggregate_iqm``)."""
    x = np.sort(np.asarray(scores, dtype=np.float64).ravel())
    if x.size == 0:
        return float("nan")
    k = int(0.25 * x.size)
    return float(x[k : x.size - k].mean())


def iqm_ci(
    scores: np.ndarray, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """IQM of ``scores`` (runs x tasks) and its stratified-bootstrap percentile CI: each
    replicate resamples the runs of every task (column) with replacement (rliable's
    ``StratifiedBootstrap``)."""
    x = np.asarray(scores, dtype=np.float64)
    x = x.reshape(-1, 1) if x.ndim == 1 else x
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    gen = rng("stratified-bootstrap", seed, *x.shape)
    picks = gen.integers(0, x.shape[0], size=(reps, *x.shape))  # (reps, runs, tasks)
    stats = [iqm(np.take_along_axis(x, p, axis=0)) for p in picks]
    tail = (1.0 - confidence) / 2.0 * 100.0
    lo, hi = np.percentile(stats, [tail, 100.0 - tail])
    return iqm(x), float(lo), float(hi)


def aggregate(
    episodes: pd.DataFrame,
    metrics: Sequence[str] = DEFAULT_METRICS,
    by: Sequence[str] = ("dataset", "split"),
    level: str = "difficulty",
    seed: int = 0,
) -> pd.DataFrame:
    """One row per (``by``..., ``level``) and an ``all`` row per ``by`` group.

    Columns: the group keys, ``episodes``, and for each metric ``m``: ``m``, ``m_lo``,
    ``m_hi`` (mean and 95% bootstrap CI).
    """
    missing = [c for c in (*by, *metrics) if c not in episodes.columns]
    if missing:
        raise ValueError(f"episode table lacks columns {missing}")
    rows = []
    for keys, group in episodes.groupby(list(by), sort=True):
        keys = keys if isinstance(keys, tuple) else (keys,)
        parts = []
        if level in group.columns:
            parts = [(str(k), g) for k, g in group.groupby(level, sort=False)]
            parts.sort(key=lambda kv: _LEVEL_ORDER.get(kv[0], 99))
        parts.append(("all", group))
        for name, part in parts:
            row = dict(zip(by, keys, strict=True))
            row[level] = name
            row["episodes"] = len(part)
            for m in metrics:
                row[m], row[f"{m}_lo"], row[f"{m}_hi"] = bootstrap_ci(
                    part[m].to_numpy(dtype=float), seed=seed
                )
            rows.append(row)
    return pd.DataFrame(rows)


_LEVEL_ORDER = {"easy": 0, "medium": 1, "hard": 2}


def format_ci(mean: float, lo: float, hi: float, scale: float = 100.0, digits: int = 1) -> str:
    """``'90.4 [88.1, 92.5]'`` (percent by default)."""
    if np.isnan(mean):
        return "-"
    return f"{mean * scale:.{digits}f} [{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]"


def _tail(confidence: float) -> float:
    return (1.0 - confidence) / 2.0 * 100.0


def _seed_resample(runs: Sequence[np.ndarray], reps: int, gen: np.random.Generator) -> np.ndarray:
    """(reps, seeds) means: each replicate draws len(runs) seeds with replacement and, for
    each drawn seed, its episodes with replacement (one seed: the episodes only)."""
    n = len(runs)
    picks = gen.integers(0, n, size=(reps, n)) if n > 1 else np.zeros((reps, 1), dtype=int)
    # every (replicate, slot) gets its own episode resample of the seed it drew
    means = np.stack(
        [run[gen.integers(0, run.size, size=(reps, n, run.size))].mean(axis=-1) for run in runs]
    )  # (seeds, reps, slots)
    return np.take_along_axis(means, picks[None], axis=0)[0]


def hierarchical_ci(
    runs: Sequence[Sequence[float] | np.ndarray] | np.ndarray,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    shared: bool = False,
) -> tuple[float, float, float]:
    """IQM of the runs' (seeds') episode means and its two-level bootstrap CI (Saravanan
    et al. 2020). ``shared=True``: ``runs`` is a (seeds x episodes) matrix of the same
    episodes, column by column (the suite's design: every seed runs the same evaluation
    episodes), and each replicate draws seeds and one set of episodes for all of them, so
    the episode variance is not divided among the seeds; else each run's episodes are its
    own and each drawn seed draws its own. One run: the episode bootstrap. NaNs when there
    are no episodes.

    >>> hierarchical_ci([[1, 1], [1, 1, 1]])
    (1.0, 1.0, 1.0)
    >>> hierarchical_ci([[1, 0], [1, 0]], shared=True)[0]
    0.5
    """
    if shared:
        x = np.atleast_2d(np.asarray(runs, dtype=np.float64))
        if x.size == 0:
            return float("nan"), float("nan"), float("nan")
        gen = rng("crossed-bootstrap", seed, *x.shape)
        seeds = (
            gen.integers(0, len(x), size=(reps, len(x)))
            if len(x) > 1
            else np.zeros((reps, 1), dtype=int)
        )
        episodes = gen.integers(0, x.shape[1], size=(reps, 1, x.shape[1]))
        resampled = np.take_along_axis(x[seeds], episodes, axis=2).mean(axis=2)  # (reps, seeds)
        point = iqm(x.mean(axis=1))
    else:
        arrays = [a for a in (np.asarray(r, dtype=np.float64).ravel() for r in runs) if a.size]
        if not arrays:
            return float("nan"), float("nan"), float("nan")
        gen = rng("hierarchical-bootstrap", seed, len(arrays), *(a.size for a in arrays))
        resampled = _seed_resample(arrays, reps, gen)  # (reps, seeds)
        point = iqm([a.mean() for a in arrays])
    k = int(0.25 * resampled.shape[1])
    trimmed = np.sort(resampled, axis=1)[:, k : resampled.shape[1] - k].mean(axis=1)
    lo, hi = np.percentile(trimmed, [_tail(confidence), 100.0 - _tail(confidence)])
    return point, float(lo), float(hi)


@dataclass(frozen=True)
class Difference:
    """``a - b`` of two rows' metric: the point estimate, its bootstrap CI and two-sided
    bootstrap p-value (for H0: no difference), over ``episodes`` shared episodes (paired)
    or not (``paired=False``)."""

    diff: float
    lo: float
    hi: float
    p: float
    paired: bool
    episodes: int
    seeds: tuple[int, int]


def _p_value(reps: np.ndarray) -> float:
    """Two-sided bootstrap p-value of H0 ``difference = 0``: twice the smaller tail."""
    tail = min(np.mean(reps <= 0.0), np.mean(reps >= 0.0))
    return float(min(1.0, 2.0 * tail))


def _difference(
    reps: np.ndarray,
    diff: float,
    confidence: float,
    paired: bool,
    episodes: int,
    seeds: tuple[int, int],
) -> Difference:
    lo, hi = np.percentile(reps, [_tail(confidence), 100.0 - _tail(confidence)])
    # rounded: the mean of 0/1 differences that is 0 must not read as 1e-17 > 0
    lo, hi, diff = (round(float(v), 12) for v in (lo, hi, diff))
    return Difference(diff, lo, hi, _p_value(np.round(reps, 12)), paired, episodes, seeds)


def paired_difference(
    a: np.ndarray | Sequence[Sequence[float]],
    b: np.ndarray | Sequence[Sequence[float]],
    reps: int = 4000,
    confidence: float = 0.95,
    seed: int = 0,
    same_runs: bool = False,
) -> Difference:
    """Paired hierarchical bootstrap of ``mean(a) - mean(b)``: ``a`` (seeds_a x episodes)
    and ``b`` (seeds_b x episodes) hold each seed's metric on the same episodes, column by
    column. Each replicate resamples a's seeds and b's seeds (independent runs; with
    ``same_runs``, row i of both is the same trained run, as an agent and its
    shuffled-goal control: one draw of seeds for both), then one set of episodes for both
    (the pairing kept): the difference of the resampled seeds' means on the resampled
    episodes."""
    x, y = (np.atleast_2d(np.asarray(m, dtype=np.float64)) for m in (a, b))
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"paired rows need the same episodes: {x.shape[1]} vs {y.shape[1]}")
    if same_runs and len(x) != len(y):
        raise ValueError(f"rows of the same runs need as many seeds: {len(x)} vs {len(y)}")
    if x.size == 0 or y.size == 0:
        nan = float("nan")
        return Difference(nan, nan, nan, nan, True, 0, (len(x), len(y)))
    gen = rng("paired-bootstrap", seed, *x.shape, *y.shape, same_runs)
    n = x.shape[1]
    picks_x = gen.integers(0, len(x), size=(reps, len(x)))
    picks_y = picks_x if same_runs else gen.integers(0, len(y), size=(reps, len(y)))
    ax = x[picks_x].mean(axis=1)  # (reps, episodes)
    by = y[picks_y].mean(axis=1)
    episodes = gen.integers(0, n, size=(reps, n))
    d = np.take_along_axis(ax - by, episodes, axis=1).mean(axis=1)
    return _difference(d, x.mean() - y.mean(), confidence, True, n, (len(x), len(y)))


def unpaired_difference(
    a: Sequence[Sequence[float] | np.ndarray],
    b: Sequence[Sequence[float] | np.ndarray],
    reps: int = 4000,
    confidence: float = 0.95,
    seed: int = 0,
) -> Difference:
    """Rows that share no episodes: each row's per-seed episodes (lists of arrays) are
    resampled hierarchically on their own and the replicates' seed means subtracted."""
    xs, ys = ([np.asarray(r, dtype=np.float64).ravel() for r in rows if len(r)] for rows in (a, b))
    if not xs or not ys:
        nan = float("nan")
        return Difference(nan, nan, nan, nan, False, 0, (len(xs), len(ys)))
    gen = rng("unpaired-bootstrap", seed, *(v.size for v in (*xs, *ys)))
    d = _seed_resample(xs, reps, gen).mean(axis=1) - _seed_resample(ys, reps, gen).mean(axis=1)
    point = np.mean([v.mean() for v in xs]) - np.mean([v.mean() for v in ys])
    return _difference(d, point, confidence, False, 0, (len(xs), len(ys)))


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values (Holm 1979), in the input's order; NaNs (claims
    not tested) stay NaN and do not count as comparisons."""
    p = np.asarray(p_values, dtype=np.float64)
    out = np.full(p.shape, np.nan)
    idx = np.flatnonzero(~np.isnan(p))
    order = idx[np.argsort(p[idx], kind="stable")]
    m, running = len(order), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return [float(round(v, 12)) for v in out]
