"""Statistics for results: bootstrap confidence intervals and per-difficulty aggregates.

Pure functions over plain arrays and DataFrames. Every interval is a seeded percentile
bootstrap of the mean: over a run's episodes in its summary (``benchmark/reporting.py``)
and over the pooled episodes of a table row's runs (``benchmark/tables.py``). rliable's
stratified bootstrap and IQM across seeds are not used yet (docs/reference.md §6).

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
