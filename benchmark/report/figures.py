"""The tables' figures: training curves per table, and the paper's model-size figure
(ImageNav success rate against parameter count).

The paper plots SR on Gibson against each method's parameter count (FGPrompt-EF: "90.4%
success rate with only 1/50 model size compared to SOTA"). Its points are an image with no
numbers in the source, so this figure shows ours only: every recorded ``imagenav`` run of a
learned agent (each variant of ``benchmark list``) at its parameter count, its SR on the
table split (mean and 95% bootstrap CI over episodes; where there are several seeds, the
IQM of their means with the range of the seeds' SRs as the bar), with the blind agent's SR
as a line. Only runs trained on ``imagenav`` under the figure's profile count (no evaluation
records of agents trained elsewhere); an agent trained by several trainers gets one point
per trainer. ``benchmark tables`` writes it as
``sr_vs_params.png`` beside the tables.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from benchmark.core.registry import load_builtins, load_entry_point, resolve_agent
from benchmark.report.stats import bootstrap_ci, iqm

if TYPE_CHECKING:
    from benchmark.report.model import TableDef


def _params(agent: str) -> float | None:

    load_builtins()
    spec, variant = resolve_agent(agent)
    if not spec.param_counter:
        return None
    return float(load_entry_point(spec.param_counter)(spec.name, variant))


def _imagenav(episodes: pd.DataFrame, split: str, profile: str | None) -> pd.DataFrame:
    """Episodes of runs trained and evaluated on imagenav ``split`` (no controls)."""
    if episodes.empty:  # no records at all (a new FGBENCH_RESULTS): nothing to draw
        return episodes
    source = episodes.get("run_source_task", pd.Series("", index=episodes.index)).fillna("")
    mask = (
        (episodes["task"] == "imagenav")
        & (episodes["run_task"] == "imagenav")
        & source.isin(["", "imagenav"])
        & (episodes["control"].fillna("") == "")
        & (episodes["dataset"] + "/" + episodes["split"] == split)
    )
    if profile is not None and "run_profile" in episodes:
        mask &= episodes["run_profile"] == profile
    elif "run_profile" in episodes:
        mask &= episodes["run_profile"] != "smoke"
    return episodes[mask]


def points(episodes: pd.DataFrame, split: str, profile: str | None = None) -> pd.DataFrame:
    """One row per learned imagenav agent and trainer: params, SR and its interval
    (fractions), seeds."""
    sel = _imagenav(episodes, split, profile)
    if sel.empty:
        return pd.DataFrame()
    if "run_trainer" not in sel:
        sel = sel.assign(run_trainer="")
    rows = []
    trainers = sel.groupby("run_agent")["run_trainer"].nunique()
    for (agent, trainer), part in sel.groupby(["run_agent", "run_trainer"]):
        params = _params(str(agent))
        if params is None:  # reference agents have no parameters
            continue
        if trainers[agent] > 1:
            agent = f"{agent} ({trainer})"
        per_run = part.groupby("run_seed")["success"].mean()
        if len(per_run) > 1:
            mean, lo, hi = iqm(per_run.to_numpy()), per_run.min(), per_run.max()
        else:
            mean, lo, hi = bootstrap_ci(part["success"].to_numpy())
        rows.append(dict(agent=agent, params=params, sr=mean, lo=lo, hi=hi, seeds=len(per_run)))
    return pd.DataFrame(rows, columns=["agent", "params", "sr", "lo", "hi", "seeds"])


def sr_vs_params(
    episodes: pd.DataFrame, out: Path, split: str, title: str, profile: str | None = None
) -> Path | None:
    """Draw the figure to ``out``; None when no learned agent has a run on ``split``."""
    pts = points(episodes, split, profile)
    if pts.empty:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    err = np.stack([pts["sr"] - pts["lo"], pts["hi"] - pts["sr"]]) * 100
    ax.errorbar(pts["params"] / 1e6, pts["sr"] * 100, yerr=err, fmt="o", capsize=3)
    blind = _imagenav(episodes, split, profile)
    blind = blind[blind["run_agent"] == "blind"]
    if len(blind):
        ax.axhline(blind["success"].mean() * 100, color="grey", ls="--", lw=1, label="blind")
        ax.legend(fontsize=7)
    ax.set_xscale("log")
    lo, hi = pts["params"].min() / 1e6 / 1.15, pts["params"].max() / 1e6 * 1.6
    ax.set_xlim(lo, hi)  # room for the labels right of the points
    ticks = [t for t in _TICKS if lo <= t <= hi]
    if len(ticks) < 2:  # a narrow range between the fixed ticks: 4 ticks of 2 digits
        ticks = sorted({float(f"{t:.2g}") for t in np.geomspace(lo * 1.05, hi / 1.05, 4)})
    ax.xaxis.set_major_locator(matplotlib.ticker.FixedLocator(ticks))
    ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("parameters (millions, log scale)")
    ax.set_ylabel(f"SR on {split} (%)")
    ax.set_title(title, fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()  # the axes' final size first: label offsets are placed in it
    labels = [
        f"{p['agent']}" + (f", {p['seeds']} seeds" if p["seeds"] > 1 else "")
        for _, p in pts.iterrows()
    ]
    offsets = _label_offsets(ax, pts, labels)
    for (_, p), label, dy in zip(pts.iterrows(), labels, offsets, strict=True):
        moved = dict(arrowstyle="-", lw=0.4, color="grey") if dy != _LABEL_DY else None
        ax.annotate(
            label,
            (p["params"] / 1e6, p["sr"] * 100),
            textcoords="offset points",
            xytext=(5, dy),
            fontsize=7,
            arrowprops=moved,
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight")  # a long label right of the axes stays in
    plt.close(fig)
    return out


#: A label's usual place: this many points above its point (and 5 to its right).
_LABEL_DY = 4.0
#: x ticks (millions of parameters) of the SR-against-parameters figure, 1-2-3-5 per decade.
_TICKS = tuple(m * 10.0**e for e in range(-2, 4) for m in (1, 1.5, 2, 3, 5))


def _label_offsets(ax, pts: pd.DataFrame, labels: list[str]) -> list[float]:
    """Vertical offsets (points) for the points' labels so that no label covers another
    label or a marker: each starts just above-right of its point and moves down or up one
    line at a time until its box (estimated from the text's length at fontsize 7) is free;
    where no position is free, the one that overlaps least."""
    xy = ax.transData.transform(np.stack([pts["params"] / 1e6, pts["sr"] * 100], axis=1))
    xy = xy * 72.0 / ax.figure.dpi  # pixels -> points, the unit of the offsets
    placed = [(x - 3.5, y - 3.5, x + 3.5, y + 3.5) for x, y in xy]  # the markers
    candidates = [_LABEL_DY] + [
        s * (9.0 * k + 3.0) + (1.0 if s > 0 else 0.0) for k in range(1, 12) for s in (-1, 1)
    ]

    def overlap(box, other) -> float:
        w = min(box[2], other[2]) - max(box[0], other[0])
        h = min(box[3], other[3]) - max(box[1], other[1])
        return w * h if w > 0 and h > 0 else 0.0

    offsets = []
    for (x, y), text in zip(xy, labels, strict=True):
        width, height = 3.9 * len(text), 8.0
        boxes = [(x + 5, y + dy, x + 5 + width, y + dy + height) for dy in candidates]
        cost = [sum(overlap(b, o) for o in placed) for b in boxes]
        best = next((i for i, c in enumerate(cost) if c == 0.0), int(np.argmin(cost)))
        placed.append(boxes[best])
        offsets.append(candidates[best])
    return offsets


def curve_figure(table: TableDef, episodes: pd.DataFrame, out_dir: Path, profile: str | None):
    """``<table>_curves.png``: the training curves of the runs behind the table (first seed)."""
    from benchmark.report.curves import plot_comparison
    from benchmark.report.model import select

    runs = {}
    for row in table.rows:
        if row.control:  # the same run as its agent's row
            continue
        sel = select(episodes, row, row.splits(table, profile), table.run_profile(profile))
        if len(sel):
            first = sel.sort_values(["run_seed", "run_dir"]).iloc[0]
            run_dir = Path(first["run_dir"])
            if first.get("run_source"):  # an evaluation record: its run's curve
                run_dir = run_dir.parent.parent / "runs" / first["run_source"]
            if (run_dir / "curve.csv").exists():
                runs[row.label] = run_dir
    return (
        plot_comparison(runs, out_dir / f"{table.name}_curves.png", table.title) if runs else None
    )
