"""Turn a run's per-episode evaluation rows into its summary and a printed table."""

from __future__ import annotations

from typing import Any

import pandas as pd

from benchmark.core.registry import TASKS
from benchmark.core.runs import Run
from benchmark.report import stats
from tasks import contract


def record_evaluation(
    run: Run, episodes: pd.DataFrame, *, wall_seconds: float, extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Write ``episodes.parquet`` and ``summary.json`` (the run is then finished); the
    summary metrics are the task contract's (``tasks/contract.py``); ``extra`` joins the
    summary (an evaluation record's ``source``)."""
    run.write_episodes(episodes)
    metrics = list(contract.summary_metrics(TASKS.load(run.cfg.task)))
    by = ("dataset", "split", "control") if "control" in episodes.columns else ("dataset", "split")
    table = stats.aggregate(episodes, metrics=metrics, by=by, seed=run.cfg.seed)
    summary = {
        "task": run.cfg.task,
        "agent": run.cfg.agent,
        "trainer": run.cfg.trainer,
        "profile": run.cfg.profile,
        "seed": run.cfg.seed,
        "episodes": len(episodes),
        "wall_seconds": round(wall_seconds, 2),
        "metrics": metrics,
        "aggregates": table.to_dict(orient="records"),
        **(extra or {}),
    }
    run.finish(summary)
    return summary


def summary_frame(summary: dict[str, Any]) -> pd.DataFrame:
    """A printable frame: one row per (dataset, split, difficulty), metrics as 'mean [CI]'."""
    ratios = contract.ratio_metrics(TASKS.load(summary["task"]))
    rows = []
    for agg in summary["aggregates"]:
        row = {k: agg[k] for k in ("dataset", "split", "difficulty", "episodes") if k in agg}
        if agg.get("control"):  # e.g. shuffled-goal: the agent with another episode's goal
            row["split"] = f"{row['split']} ({agg['control']})"
        for m in summary["metrics"]:
            scale, digits = (1.0, 2) if m in ratios else (100.0, 1)
            row[m.upper()] = stats.format_ci(
                agg[m], agg[f"{m}_lo"], agg[f"{m}_hi"], scale=scale, digits=digits
            )
        rows.append(row)
    return pd.DataFrame(rows)


def summary_table(run: Run) -> str:
    summary = run.read_json("summary.json")
    head = (
        f"{summary['task']} / {summary['agent']} / trainer {summary['trainer']} / "
        f"profile {summary['profile']} / seed {summary['seed']}: {summary['episodes']} episodes "
        f"in {summary['wall_seconds']:.1f} s (ours; mean [95% bootstrap CI], rates in %)"
    )
    return head + "\n" + summary_frame(summary).to_markdown(index=False)
