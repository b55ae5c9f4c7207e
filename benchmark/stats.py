"""Statistics for results: bootstrap confidence intervals and per-difficulty aggregates.

Pure functions over plain arrays and DataFrames. A run's summary (``benchmark/reporting.py``)
and a table cell with one seed give the mean of the episodes with a seeded percentile
bootstrap CI over them; a table cell with several seeds gives the interquartile mean
(IQM) of the runs' scores with a stratified bootstrap CI over runs, as Agarwal et al.
(NeurIPS 2021) and their rliable library recommend for few-run deep RL
(:func:`iqm_ci`; docs/reference.md §6). ``rliable.metrics.aggregate_iqm`` is scipy's 25%
trimmed mean, computed here the same way; rliable's own bootstrap (``rliable.library``)
cannot run beside pandas 3 (its ``arch`` dependency fails to import), so the stratified
bootstrap is the few lines below.

Example:
    >>> mean, lo, hi = bootstrap_ci([1, 1, 1, 1])
    >>> (mean, lo, hi)
    (1.0, 1.0, 1.0)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from benchmark.core.seeding import rng

DEFAULT_METRICS = ("success", "spl", "soft_spl")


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
