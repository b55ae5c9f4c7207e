"""Success against training budget: the slope of an imitation recipe and what it extrapolates to.

A mini run's budget is the number of oracle-labelled frames it was trained on: the DART
demos plus every DAgger round's frames (the ``record-*`` rows of ``curve.csv``). Given runs
of one recipe at several budgets (e.g. ``--set il.demos=2500 --set il.dagger_episodes=500``
beside the profile's 5,000 and 1,000), :func:`report` fits, per evaluation split,

    SR (%) = a + b * log2(frames)

by least squares over the runs (each seed a point), so ``b`` is the gain per doubling of the
data, and solves it for a target SR. The slope's 95% interval comes from a bootstrap that
resamples the seeds within each budget (runs of the same ``il.demos`` and
``il.dagger_episodes``), then each run's episodes (seeded,
:mod:`benchmark.core.seeding`), and refits; with one seed per budget it covers evaluation
noise only, not the seed's (the table says how many seeds each budget has). Where the
interval reaches 0 the extrapolation is reported as none. The runs must be one recipe:
only the budget, the seed and the worker counts may differ (:data:`BUDGET_FIELDS`).

A log-linear fit is the usual first model of data scaling in imitation (success grows by
roughly equal steps per doubling of demonstrations over the measured range); it says
nothing beyond that range that a measurement has not, so the extrapolated budget is a
forecast, labelled as one.

``benchmark budget`` writes the table (markdown, csv) and a figure (SR with its 95% CI
against frames, the fit, and the blind agent's SR where a record of it is given).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.core.config import stored_flat
from benchmark.core.errors import UsageError
from benchmark.core.seeding import rng
from benchmark.report.stats import bootstrap_ci

BOOTSTRAP_REPS = 2000
#: Fields that may differ between the runs of one recipe: its budget, the seed, and how
#: many processes/envs did the work.
BUDGET_FIELDS = (
    "il.demos",
    "il.dagger_episodes",
    "seed",
    "il.record_workers",
    "il.record_envs",
    "eval.workers",
    "device",
)


def record(path: Path) -> dict:
    """One run record: its id, recipe (flat config), labelled frames, wall time, episodes."""

    need = [path / n for n in ("config.json", "curve.csv", "episodes.parquet", "meta.json")]
    if missing := [p.name for p in need if not p.exists()]:
        raise UsageError(f"{path}: not a finished run record (missing {', '.join(missing)})")
    try:
        cfg = stored_flat(json.loads((path / "config.json").read_text()))
        curve = pd.read_csv(path / "curve.csv")
        meta = json.loads((path / "meta.json").read_text())
        episodes = record_episodes(path)
        rows = {
            str(s): f
            for s, f in zip(curve["stage"], curve["frames"], strict=True)
            if str(s).startswith("record-")
        }  # one row per stage: a resume's repeat once
    except (KeyError, ValueError, json.JSONDecodeError) as err:
        raise UsageError(f"{path.name}: unreadable run record ({err!r})") from None
    if "record-demos" not in rows:  # demos recorded by another run: read their own stats
        rows["record-demos"] = _demo_frames(path)
    frames = sum(float(f) for f in rows.values())
    if not frames > 0:
        raise UsageError(
            f"{path.name}: no labelled frames in its curve (only imitation runs "
            "have a budget in oracle-labelled frames)"
        )
    return {
        "run": str(path),
        "recipe": {k: v for k, v in cfg.items() if k not in BUDGET_FIELDS},
        "seed": cfg["seed"],
        "frames": int(frames),
        "wall_s": _wall_s(meta),
        "budget": f"{cfg.get('il.demos')} demos + {cfg.get('il.dagger_episodes')} DAgger",
        "episodes": episodes,
    }


def _demo_frames(path: Path) -> float:
    """Frames of the shared demo set a run loaded (``imitation.json``'s key, under the data
    root's ``demos/``), for a run that did not record them itself."""
    from baselines.trainers.common import data_root

    info = path / "imitation.json"
    key = json.loads(info.read_text()).get("demo_key") if info.exists() else None
    stats = data_root() / "demos" / str(key) / "complete.json"
    if not key or not stats.exists():
        raise UsageError(
            f"{path.name}: its demos were recorded by another run and their set "
            f"({key or 'no demo_key in imitation.json'}) is not under "
            f"{data_root() / 'demos'}; set FGBENCH_DATA to the data root that "
            "holds it"
        )
    return float(json.loads(stats.read_text())["frames"])


def record_episodes(path: Path) -> pd.DataFrame:
    """A record's episodes without controls (shuffled goal etc.)."""
    if not (path / "episodes.parquet").exists():
        raise UsageError(f"{path}: not a finished run record (no episodes.parquet)")
    episodes = pd.read_parquet(path / "episodes.parquet")
    if missing := {"dataset", "split", "success"} - set(episodes.columns):
        raise UsageError(f"{path.name}: episodes.parquet lacks {', '.join(sorted(missing))}")
    control = episodes["control"] if "control" in episodes else pd.Series("", episodes.index)
    return episodes[control.fillna("") == ""]


def _wall_s(meta: dict) -> float:
    """Started to finished (a resumed run's idle time between sessions included)."""
    from datetime import datetime

    if "started" not in meta or "finished" not in meta:
        return math.nan
    t0, t1 = (datetime.fromisoformat(meta[k]) for k in ("started", "finished"))
    return (t1 - t0).total_seconds()


def _fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    b, a = np.polyfit(x, y, 1)
    return float(a), float(b)


def extrapolate(a: float, b: float, target: float) -> float:
    """Frames at which ``a + b log2(frames)`` reaches ``target``; inf when b <= 0 or beyond
    a float."""
    if b <= 0:
        return math.inf
    try:
        return 2.0 ** ((target - a) / b)
    except OverflowError:
        return math.inf


def _check_one_recipe(runs: list[dict]) -> None:
    first = runs[0]
    for r in runs[1:]:
        diff = sorted(
            k
            for k in first["recipe"].keys() | r["recipe"].keys()
            if first["recipe"].get(k) != r["recipe"].get(k)
        )
        if diff:
            k = diff[0]
            raise UsageError(
                f"budget: {r['run']} is not the recipe of {first['run']} ({k}: "
                f"{r['recipe'].get(k)!r} vs {first['recipe'].get(k)!r}); only "
                f"{', '.join(BUDGET_FIELDS)} may differ"
            )


def _slope_ci(g: pd.DataFrame, x: np.ndarray, split: str) -> tuple[float, float]:
    """95% interval of the slope: resample the seeds within each budget, then each run's
    episodes, and refit. With one seed per budget it covers evaluation noise only."""
    gen = rng("budget-slope", split)
    groups = [np.flatnonzero(g["budget"].to_numpy() == b) for b in g["budget"].unique()]
    slopes = []
    for _ in range(BOOTSTRAP_REPS):
        picks = np.concatenate([idx[gen.integers(0, len(idx), len(idx))] for idx in groups])
        ys = [100 * s[gen.integers(0, len(s), len(s))].mean() for s in g["_success"].iloc[picks]]
        slopes.append(_fit(x[picks], np.asarray(ys))[1])
    lo, hi = np.percentile(slopes, [2.5, 97.5])
    return float(lo), float(hi)


def report(paths: list[Path], targets: dict[str, float]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(points, fits): SR per run and split, and per split the fit, its slope CI and the
    frames at which the fit reaches ``targets[split]`` (%)."""
    runs = [record(p) for p in paths]
    _check_one_recipe(runs)
    points = []
    for r in runs:
        for (ds, split), g in r["episodes"].groupby(["dataset", "split"], sort=True):
            sr, lo, hi = bootstrap_ci(g["success"].to_numpy())
            points.append(
                {
                    "run": r["run"],
                    "seed": r["seed"],
                    "split": f"{ds}/{split}",
                    "budget": r["budget"],
                    "frames": r["frames"],
                    "wall_min": round(r["wall_s"] / 60, 1),
                    "episodes": len(g),
                    "sr": 100 * sr,
                    "sr_lo": 100 * lo,
                    "sr_hi": 100 * hi,
                    "_success": g["success"].to_numpy(),
                }
            )
    pts = pd.DataFrame(points)
    fits = []
    for split, g in pts.groupby("split", sort=True):
        if g["budget"].nunique() < 2:
            raise UsageError(
                f"budget: the runs' {split} episodes come from one budget "
                f"({g['budget'].iloc[0]}); give runs of at least two budgets "
                "(--set il.demos=N --set il.dagger_episodes=M)"
            )
        x = np.log2(g["frames"].to_numpy(dtype=np.float64))
        a, b = _fit(x, g["sr"].to_numpy())
        lo, hi = _slope_ci(g, x, split)
        target = targets.get(split)
        frames = extrapolate(a, b, target) if target is not None and lo > 0 else math.nan
        seeds = g.groupby("budget")["seed"].nunique()
        fits.append(
            {
                "split": split,
                "runs": len(g),
                "budgets": len(seeds),
                "min_seeds_per_budget": int(seeds.min()),
                "intercept": a,
                "slope_per_doubling": b,
                "slope_lo": lo,
                "slope_hi": hi,
                "target_sr": target,
                "frames_at_target": frames,
                "x_largest_budget": frames / g["frames"].max(),
            }
        )
    return pts.drop(columns="_success"), pd.DataFrame(fits)


def figure(
    points: pd.DataFrame, fits: pd.DataFrame, out: Path, blind: dict[str, float], title: str
) -> Path:
    """SR (95% CI) against labelled frames per split, the fit and the blind agent's SR."""
    from benchmark.report.curves import _pyplot

    plt = _pyplot()
    splits = list(fits["split"])
    fig, axes = plt.subplots(1, len(splits), figsize=(5 * len(splits), 4), squeeze=False)
    for ax, split in zip(axes[0], splits, strict=True):
        p = points[points["split"] == split]
        f = fits[fits["split"] == split].iloc[0]
        ax.errorbar(
            p["frames"],
            p["sr"],
            yerr=[p["sr"] - p["sr_lo"], p["sr_hi"] - p["sr"]],
            fmt="o",
            capsize=3,
            label="runs (95% CI)",
        )
        xs = np.geomspace(p["frames"].min() / 1.5, p["frames"].max() * 4, 50)
        ax.plot(
            xs,
            f["intercept"] + f["slope_per_doubling"] * np.log2(xs),
            "--",
            label=f"fit: {f['slope_per_doubling']:+.1f} pts / doubling",
        )
        if split in blind:
            ax.axhline(blind[split], color="grey", lw=1, label="blind")
        if f["target_sr"] is not None and not math.isnan(f["target_sr"]):
            ax.axhline(f["target_sr"], color="red", lw=1, ls=":", label="target")
        ax.set_xscale("log", base=2)
        ax.set(title=split, xlabel="oracle-labelled frames", ylabel="SR (%)")
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
