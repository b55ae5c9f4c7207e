"""Judging a table's claims: the paired hierarchical bootstrap of two rows' per-episode
difference, its verdict, and the verdict after Holm's correction over the table's claims
(``docs/statistics.md``)."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from benchmark.report import stats
from benchmark.report.model import Claim


def run_unit(part: pd.DataFrame) -> pd.Series:
    """The trained run each episode row comes from (a seed of its row): an evaluation
    record's training run, else the run's own record."""
    source = part["run_source"].fillna("") if "run_source" in part else ""
    own = part["run_dir"].map(lambda d: Path(d).name) if "run_dir" in part else part["run_seed"]
    return own.where(source == "", source) if isinstance(source, pd.Series) else own


def by_run(part: pd.DataFrame, column: str) -> pd.DataFrame | None:
    """(training runs x episodes) of ``column``, episodes keyed by ``EPISODE_KEY`` (None:
    the rows carry no episode ids)."""
    keys = [k for k in EPISODE_KEY if k in part]
    if "episode_id" not in keys:
        return None
    frame = part.assign(run_unit=run_unit(part))
    return frame.pivot_table(index="run_unit", columns=keys, values=column, aggfunc="mean")


#: What pairs two rows' episodes: the same evaluation episode of the same split.
EPISODE_KEY = ("dataset", "split", "difficulty", "episode_id")


def compare(a: pd.DataFrame, b: pd.DataFrame, column: str, seed: int = 0) -> stats.Difference:
    """``a - b`` on ``column`` for two rows' episodes: the paired hierarchical bootstrap over
    the episodes every training run (seed) of both rows has (``EPISODE_KEY``), else the
    unpaired one."""
    mats = [by_run(part, column) for part in (a, b)]
    if mats[0] is not None and mats[1] is not None:
        shared = mats[0].columns.intersection(mats[1].columns)
        x, y = (m[shared].dropna(axis=1) for m in mats)
        shared = x.columns.intersection(y.columns)
        if len(shared):
            # the same trained runs behind both rows (an agent and its control): seeds
            # drawn once for both
            same = list(x.index) == list(y.index)
            return stats.paired_difference(
                x[shared].to_numpy(), y[shared].to_numpy(), seed=seed, same_runs=same
            )
    runs = [[g[column].to_numpy(float) for _, g in part.groupby(run_unit(part))] for part in (a, b)]
    return stats.unpaired_difference(*runs, seed=seed)


#: Per-episode columns that count the agent's actions: an episode's length.
LENGTH_COLUMNS = {"num_decisions": "decisions", "num_steps": "steps"}
#: Episodes a learned row needs before a constant episode length counts as a collapse.
COLLAPSE_MIN_EPISODES = 20


def collapse(part: pd.DataFrame) -> str | None:
    """Why a learned row's policy counts as collapsed, or None: every one of its episodes
    (at least :data:`COLLAPSE_MIN_EPISODES`, over every seed and difficulty) has the same
    length, so the policy acts alike whatever it sees (rearrangement's ResNet9 late fusion:
    3 decisions in each of its 102 episodes, whether 1, 2 or 3 objects were moved). Claims
    that involve such a row are left out, not decided."""
    learned = "run_trainer" in part and (part["run_trainer"] != "none").all()
    if not learned or len(part) < COLLAPSE_MIN_EPISODES:
        return None
    for column, unit in LENGTH_COLUMNS.items():
        values = part[column].dropna() if column in part else ()
        if len(values) == len(part) and values.nunique() == 1:
            return f"every one of its {len(part)} episodes takes {values.iloc[0]:g} {unit}"
    return None


def verdicts(claims: tuple[Claim, ...], parts: dict, scales: dict[str, float]) -> list[str]:
    """One line per claim: the paired difference with its 95% CI and p-value, the verdict it
    gives, and the verdict after Holm's correction over the table's tested claims. A claim
    on a collapsed row (:func:`collapse`) is left out of the test and of Holm's family."""
    diffs = []
    for claim in claims:
        a, b = parts.get((claim.better, claim.metric)), parts.get((claim.worse, claim.metric))
        if a is None or b is None or any(math.isnan(v) for v in (*a[2], *b[2])):
            diffs.append(None)
            continue
        why = [(label, collapse(x[0])) for label, x in ((claim.better, a), (claim.worse, b))]
        why = [(label, w) for label, w in why if w]
        if why:
            diffs.append(why[0])
            continue
        d = compare(a[0], b[0], a[1])
        if claim.lower_is_better:  # the claim's direction: positive = holds
            d = stats.Difference(-d.diff, -d.hi, -d.lo, d.p, d.paired, d.episodes, d.seeds)
        diffs.append((d, a[2][0], b[2][0]))
    adjusted = stats.holm(
        [x[0].p if x and not isinstance(x[0], str) else float("nan") for x in diffs]
    )
    return [
        _verdict(c, x, p, scales[c.metric]) for c, x, p in zip(claims, diffs, adjusted, strict=True)
    ]


def _p(p: float) -> str:
    """A bootstrap p-value as printed: below the 4,000 replicates' resolution, a bound."""
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


def _decide(d: stats.Difference, p: float | None = None) -> str:
    """``agrees`` / ``disagrees`` / ``equal`` (within the margin) / ``inconclusive`` from the
    difference's CI (``p`` given: from the corrected p-value at 0.05 instead)."""
    apart = (p < 0.05) if p is not None else (d.lo > 0 or d.hi < 0)
    if apart:
        return "agrees" if d.diff > 0 else "disagrees"
    margin = stats.EQUIVALENCE_MARGIN
    return "equal" if -margin <= d.lo and d.hi <= margin else "inconclusive"


_WORDS = {
    "agrees": "ours agrees",
    "disagrees": "ours disagrees",
    "inconclusive": "inconclusive",
    "equal": f"ours disagrees: equal within +-{stats.EQUIVALENCE_MARGIN}",
}


def _verdict(claim: Claim, result, p_holm: float, scale: float = 100.0) -> str:
    """One claim's line (``result``: (difference, better's cell, worse's cell) or None)."""
    if result is None:
        return f"- {claim.text}: untested (missing runs)"
    if isinstance(result[0], str):  # (row label, why it collapsed)
        return (
            f"- {claim.text}: left out (the row '{result[0]}' is a collapsed policy: {result[1]})"
        )
    d, a, b = result
    digits = decimals(scale)
    raw, corrected = _decide(d), _decide(d, p_holm)
    seeds = f"{d.seeds[0]} vs {d.seeds[1]} seeds"
    how = (
        f"paired over {d.episodes} episodes x {seeds}"
        if d.paired
        else f"unpaired: the rows share no episodes; {seeds}"
    )
    sign = -1.0 if claim.lower_is_better else 1.0  # printed as better - worse, as measured
    lo, hi = sorted((sign * d.lo * scale, sign * d.hi * scale))
    nums = (
        f"({claim.metric} {a * scale:.{digits}f} vs {b * scale:.{digits}f}; difference "
        f"{sign * d.diff * scale:+.{digits}f} [{lo:+.{digits}f}, {hi:+.{digits}f}], "
        f"{_p(d.p)}, {how})"
    )
    line = f"- {claim.text}: {_WORDS[raw]}"
    if raw == "inconclusive":
        way = (
            "equal means"
            if d.diff == 0
            else f"ours points {'the same way' if d.diff > 0 else 'the other way'}"
        )
        line += f" ({way})"
    holm = f"Holm-corrected over the table's claims: {_WORDS[corrected]} ({_p(p_holm)})"
    return f"{line} {nums}; {holm}"


def decimals(scale: float) -> int:
    """Decimals a cell prints: 1 for percentages, 2 for a metric in its own unit (E)."""
    return 1 if scale == 100.0 else 2
