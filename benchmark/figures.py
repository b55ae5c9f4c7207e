"""The paper's model-size figure: ImageNav success rate against parameter count.

The paper plots SR on Gibson against each method's parameter count (FGPrompt-EF: "90.4%
success rate with only 1/50 model size compared to SOTA"). Its points are an image with no
numbers in the source, so this figure shows ours only: every recorded ``imagenav`` run of a
learned agent (each variant of ``benchmark list``) at its parameter count, its SR on the
table split (mean and 95% bootstrap CI over episodes; IQM over seeds where there are
several), with the blind agent's SR as a line. ``benchmark tables`` writes it as
``sr_vs_params.png`` beside the tables.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.stats import bootstrap_ci, iqm


def _params(agent: str) -> float | None:
    from benchmark.core.registry import load_builtins, load_entry_point, resolve_agent

    load_builtins()
    spec, variant = resolve_agent(agent)
    if not spec.param_counter:
        return None
    return float(load_entry_point(spec.param_counter)(spec.name, variant))


def points(episodes: pd.DataFrame, split: str) -> pd.DataFrame:
    """One row per learned imagenav agent: params, SR and its CI (fractions), seeds."""
    sel = episodes[(episodes["task"] == "imagenav") & (episodes["run_task"] == "imagenav")
                   & (episodes["control"].fillna("") == "")
                   & (episodes["dataset"] + "/" + episodes["split"] == split)]  # fmt: skip
    rows = []
    for agent, part in sel.groupby("run_agent"):
        params = _params(str(agent))
        if params is None:  # reference agents have no parameters
            continue
        per_run = part.groupby("run_seed")["success"].mean()
        if len(per_run) > 1:
            mean, lo, hi = iqm(per_run.to_numpy()), per_run.min(), per_run.max()
        else:
            mean, lo, hi = bootstrap_ci(part["success"].to_numpy())
        rows.append(dict(agent=agent, params=params, sr=mean, lo=lo, hi=hi, seeds=len(per_run)))
    return pd.DataFrame(rows, columns=["agent", "params", "sr", "lo", "hi", "seeds"])


def sr_vs_params(episodes: pd.DataFrame, out: Path, split: str, title: str) -> Path | None:
    """Draw the figure to ``out``; None when no learned agent has a run on ``split``."""
    pts = points(episodes, split)
    if pts.empty:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    err = np.stack([pts["sr"] - pts["lo"], pts["hi"] - pts["sr"]]) * 100
    ax.errorbar(pts["params"] / 1e6, pts["sr"] * 100, yerr=err, fmt="o", capsize=3)
    for _, p in pts.iterrows():
        ax.annotate(f"{p['agent']}" + (f" ({p['seeds']} seeds)" if p["seeds"] > 1 else ""),
                    (p["params"] / 1e6, p["sr"] * 100), textcoords="offset points",
                    xytext=(5, 4), fontsize=7)  # fmt: skip
    blind = episodes[(episodes["task"] == "imagenav") & (episodes["run_agent"] == "blind")
                     & (episodes["dataset"] + "/" + episodes["split"] == split)]  # fmt: skip
    if len(blind):
        ax.axhline(blind["success"].mean() * 100, color="grey", ls="--", lw=1, label="blind")
        ax.legend(fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("parameters (millions, log scale)")
    ax.set_ylabel(f"SR on {split} (%)")
    ax.set_title(title, fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
