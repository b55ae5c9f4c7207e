"""Reading the recorded runs and evaluation records that fill the tables, one row per
episode, through ``benchmark/core/records.py`` (an unreadable record is skipped with a
warning, never read as other numbers)."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

from benchmark.core import records
from benchmark.core.records import RecordError
from benchmark.core.registry import TASKS, load_builtins
from benchmark.core.runs import (
    provenance,
    results_root,
    source_started,
)
from tasks import contract


def load_runs(root: Path | None = None) -> pd.DataFrame:
    """All finished runs' episodes, and those of the evaluation records of trained runs
    on other tasks/splits (``results/evals/``, ``benchmark eval``), one row per episode,
    with run identity columns (``run_source``: the training run of an evaluation record,
    else empty)."""
    root = root or results_root()
    frames = []
    summaries = [
        *sorted((root / "runs").glob("*/summary.json")),
        *sorted((root / "evals").glob("*/summary.json")),
    ]
    for summary_path in summaries:
        record = summary_path.parent
        try:
            summary, df = read_record(record)
        except RecordError as err:  # one bad record only: never a number of a table
            kind = "evaluation record" if record.parent.name == "evals" else "run"
            print(
                f"warning: skipping {kind} {record.name}: {err.path.name}: {err.why}; rerun it "
                "with --overwrite",
                file=sys.stderr,
            )
            continue
        if df is None:
            continue
        source = summary.get("source")
        source = source if isinstance(source, dict) else {}
        stale = stale_reason(source, root / "runs") if source else None
        if stale:
            print(
                f"warning: skipping evaluation record {summary_path.parent.name}: {stale}; "
                "rerun its benchmark eval with --overwrite",
                file=sys.stderr,
            )
            continue
        for key in ("agent", "trainer", "profile", "seed"):
            df[f"run_{key}"] = summary[key]
        prov = provenance(summary_path.parent)
        src_dir = root / "runs" / str(source.get("run", "")) if source else None
        src = provenance(src_dir) if src_dir and src_dir.is_dir() else None
        changed = {**(src.overrides if src else {}), **prov.overrides}  # the run's, its own
        df["run_dirty"] = prov.dirty or bool(src and src.dirty)
        df["run_overrides"] = ", ".join(f"{k}={v}" for k, v in changed.items())
        df["run_task"] = summary["task"]
        df["run_dir"] = str(summary_path.parent)
        df["run_source"] = source.get("run", "")
        df["run_source_task"] = source.get("task", "")
        frames.append(df)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def read_record(record: Path) -> tuple[dict, pd.DataFrame | None]:
    """A finished record's summary and episodes (None: it has no episode table), both
    checked (``benchmark/core/records.py``): the summary's fields and types, the episode
    table's columns, row count and metric ranges for its task."""

    summary = records.read_summary(record)
    if not (record / "episodes.parquet").exists():
        return summary, None
    load_builtins()
    if summary["task"] not in TASKS.names():
        raise RecordError(record / "summary.json", f"task '{summary['task']}' is not registered")
    cls = TASKS.load(summary["task"])
    episodes = records.read_episodes(record, cls, contract.columns(cls), summary["episodes"])
    return summary, episodes


def stale_reason(source: dict, runs: Path) -> str | None:
    """Why an evaluation record no longer stands for its training run (None: it does, or
    the run is not here to compare with)."""
    run_dir = runs / str(source.get("run", ""))
    if not (run_dir / "meta.json").exists():
        return None
    if source_started(run_dir) != source.get("started"):
        return f"its run {run_dir.name} was retrained after it was recorded"
    return None
