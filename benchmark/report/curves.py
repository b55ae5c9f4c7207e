"""Training curves as pictures: one per run (``curve.png``) and one per compared table.

A run's ``curve.csv`` has one of two shapes. PPO rows carry ``step`` with the rolling
``success_rate`` / ``spl`` of finished training episodes and the losses; imitation rows
carry ``stage`` (``bc``, ``dagger1``, ...) and ``epoch`` with teacher-forced train and
held-out losses/accuracies, ``prior_val_loss`` (the loss of a policy that ignores its
inputs: the learnability line) and ``record-*`` rows with the success rate of each round's
rollouts. Imitation epochs are drawn on one axis numbered across stages, with a dotted
line where a stage (a DAgger round) starts.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_image_grid(fig, axes, out: str) -> str:
    """Finish a grid of image panels (no ticks, tight layout) and write it to ``out``."""
    import os

    plt = _pyplot()
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    os.makedirs(os.path.dirname(str(out)) or ".", exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return str(out)


def _epochs(curve: pd.DataFrame) -> pd.DataFrame:
    rows = curve[curve["epoch"].notna()].copy() if "epoch" in curve else curve.iloc[0:0]
    rows["x"] = range(1, len(rows) + 1)
    return rows


def _draw_imitation(axes, curve: pd.DataFrame, label: str = "", color=None) -> None:
    ep = _epochs(curve)
    loss_ax, acc_ax, sr_ax = axes
    if ep.empty:
        return
    loss_ax.plot(ep["x"], ep["val_loss"], color=color, label=f"{label} held-out".strip())
    if not label:
        loss_ax.plot(ep["x"], ep["train_loss"], color="grey", alpha=0.6, label="train")
    if "prior_val_loss" in ep and ep["prior_val_loss"].notna().any():
        loss_ax.plot(
            ep["x"],
            ep["prior_val_loss"],
            color=color or "black",
            ls=":",
            alpha=0.7,
            label=f"{label} label prior".strip(),
        )
    acc_ax.plot(ep["x"], ep["val_acc"], color=color, label=label or "held-out")
    for _, first in ep.groupby("stage", sort=False).head(1).iloc[1:].iterrows():
        for ax in (loss_ax, acc_ax):
            ax.axvline(first["x"], color="grey", ls=":", lw=0.8)
    rec = curve[curve["stage"].astype(str).str.startswith("record-dagger")]
    if len(rec):
        sr_ax.plot(
            range(1, len(rec) + 1),
            rec["success_rate"],
            marker="o",
            color=color,
            label=label or "rollouts",
        )
    loss_ax.set(xlabel="epoch (all stages)", ylabel="cross-entropy")
    acc_ax.set(xlabel="epoch (all stages)", ylabel="held-out accuracy")
    sr_ax.set(xlabel="DAgger round", ylabel="training-rollout SR", ylim=(-0.02, 1.02))


def _draw_ppo(axes, curve: pd.DataFrame, label: str = "", color=None) -> None:
    sr_ax, spl_ax, loss_ax = axes
    # Columns appear only once an episode has finished / an update has run.
    for ax, column, name in (
        (sr_ax, "success_rate", "SR"),
        (spl_ax, "spl", "SPL"),
        (loss_ax, "loss_entropy", "entropy"),
    ):
        if column in curve:
            ax.plot(curve["step"], curve[column], color=color, label=label or name)
    sr_ax.set(xlabel="env steps", ylabel="training SR")
    spl_ax.set(xlabel="env steps", ylabel="training SPL")
    loss_ax.set(xlabel="env steps", ylabel="policy entropy")


def _draw(axes, curve: pd.DataFrame, label: str = "", color=None) -> None:
    if "step" in curve:
        _draw_ppo(axes, curve, label, color)
    else:
        _draw_imitation(axes, curve, label, color)


def _read(run_dir: Path) -> pd.DataFrame | None:
    path = Path(run_dir) / "curve.csv"
    return pd.read_csv(path) if path.exists() and path.stat().st_size else None


def _figure(curves: dict[str, pd.DataFrame], out: Path, title: str) -> Path:
    """One row of three panels; ``{"": curve}`` draws a single run with its train curve."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (label, curve) in enumerate(curves.items()):
        _draw(axes, curve, label, colors[i % len(colors)] if label else None)
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.has_data():
            ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_run(run_dir: Path, out: Path | None = None) -> Path | None:
    """``curve.png`` beside a run's ``curve.csv`` (None when the run has no curve)."""
    curve = _read(run_dir)
    if curve is None:
        return None
    return _figure({"": curve}, out or Path(run_dir) / "curve.png", Path(run_dir).name)


def plot_comparison(runs: dict[str, Path], out: Path, title: str) -> Path | None:
    """Several runs' curves overlaid (label -> run directory); runs of one trainer kind."""
    curves = {k: c for k, p in runs.items() if (c := _read(p)) is not None}
    if not curves:
        return None
    if len({"step" in c for c in curves.values()}) > 1:
        # PPO and imitation runs do not share axes: draw the majority kind
        ppo = sum("step" in c for c in curves.values()) * 2 >= len(curves)
        curves = {k: c for k, c in curves.items() if ("step" in c) == ppo}
    return _figure(curves, out, title)
