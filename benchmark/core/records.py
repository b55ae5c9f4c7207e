"""Reading a record back: one reader, with a schema and range check, for every command
that trusts a finished or unfinished record (``tables``, ``eval``, ``sweep``, ``runs``,
``run --resume`` and ``run --skip-recorded``).

A record's files are written by the suite (``benchmark/core/runs.py``), but they live in a
shared, hand-editable folder: a file can be truncated, replaced by valid JSON of the wrong
shape, or hold values that no run produces. Each reader returns the file's content only
when it has the shape the suite writes; otherwise it raises :class:`RecordError`, a
one-line :class:`~benchmark.core.errors.UsageError` naming the file and what is wrong with
it. ``tables`` turns it into a one-line skip warning; every other command stops on it.

>>> import tempfile, pathlib
>>> record = pathlib.Path(tempfile.mkdtemp())
>>> _ = (record / "summary.json").write_text("[]")
>>> read_summary(record)
Traceback (most recent call last):
...
benchmark.core.records.RecordError: .../summary.json is unreadable (not a JSON object but ...
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from benchmark.core.errors import UsageError, reason

NUMBER = (int, float)
#: Fields every ``summary.json`` has, with their JSON types (``benchmark/reporting.py``).
SUMMARY_FIELDS: dict[str, Any] = {
    "task": str,
    "agent": str,
    "trainer": str,
    "profile": str,
    "seed": int,
    "episodes": int,
    "wall_seconds": NUMBER,
    "metrics": list,
    "aggregates": list,
}
#: Fields every ``config.json`` has (``benchmark/core/config.py``: ``RunConfig``).
CONFIG_FIELDS: dict[str, Any] = {
    "task": str,
    "agent": str,
    "trainer": str,
    "profile": str,
    "seed": int,
    "env": dict,
    "ppo": dict,
    "il": dict,
    "train": dict,
    "eval": dict,
}


class RecordError(UsageError):
    """A record file that is missing, unreadable, or not what the suite writes."""

    def __init__(
        self, path: Path, why: str, fix: str = "repair it, or rerun its run with --overwrite"
    ) -> None:
        self.path, self.why = Path(path), why
        super().__init__(f"{path} is unreadable ({why}); {fix}")


def _refuse_constant(name: str) -> float:
    raise ValueError(f"non-standard JSON number {name}")


def load_json(path: Path) -> Any:
    """``path``'s JSON; NaN and Infinity (which Python writes but JSON has not) refused."""
    try:
        text = Path(path).read_text()
    except UnicodeDecodeError as err:
        raise RecordError(path, f"not UTF-8 text: {reason(err)}") from None
    except OSError as err:
        raise RecordError(path, err.strerror or reason(err)) from None
    if not text.strip():
        raise RecordError(path, "empty file")
    try:
        return json.loads(text, parse_constant=_refuse_constant)
    except ValueError as err:
        raise RecordError(path, f"not JSON: {reason(err)}") from None


def _typename(value: Any) -> str:
    names = {
        dict: "an object",
        list: "a list",
        str: "a string",
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        type(None): "null",
    }
    return names.get(type(value), type(value).__name__)


def _is(value: Any, kind: Any) -> bool:
    if isinstance(value, bool):  # JSON true is not a number
        return kind is bool
    if kind == NUMBER:
        return isinstance(value, NUMBER) and math.isfinite(value)
    return isinstance(value, kind)


def read_object(path: Path, fields: dict[str, Any] | None = None) -> dict[str, Any]:
    """A JSON object whose ``fields`` are present with their types."""
    data = load_json(path)
    if not isinstance(data, dict):
        raise RecordError(path, f"not a JSON object but {_typename(data)}")
    for key, kind in (fields or {}).items():
        if key not in data:
            raise RecordError(path, f"no field '{key}'")
        if not _is(data[key], kind):
            want = "a finite number" if kind == NUMBER else _typename(kind())
            raise RecordError(path, f"field '{key}' is {_typename(data[key])}, not {want}")
    return data


def read_summary(record: Path) -> dict[str, Any]:
    """``summary.json`` of a finished run or evaluation record, checked: identity fields,
    ``episodes >= 0``, ``metrics`` names, and each aggregate row holds every metric and
    its interval as finite numbers."""
    path = Path(record) / "summary.json"
    data = read_object(path, SUMMARY_FIELDS)
    if data["episodes"] < 0 or data["seed"] < 0 or data["wall_seconds"] < 0:
        raise RecordError(path, "a negative episode count, seed or wall time")
    if not all(isinstance(m, str) for m in data["metrics"]):
        raise RecordError(path, "'metrics' is not a list of names")
    for i, agg in enumerate(data["aggregates"]):
        if not isinstance(agg, dict):
            raise RecordError(path, f"aggregate {i} is {_typename(agg)}, not an object")
        for m in data["metrics"]:
            for key in (m, f"{m}_lo", f"{m}_hi"):
                if not _is(agg.get(key), NUMBER):
                    raise RecordError(path, f"aggregate {i}: '{key}' is not a finite number")
    return data


def read_config(record: Path) -> dict[str, Any]:
    """``config.json``: an object with the run's identity and every config section."""
    return read_object(Path(record) / "config.json", CONFIG_FIELDS)


def read_meta(record: Path) -> dict[str, Any]:
    """``meta.json``: an object whose ``sessions`` (if any) is a list of objects."""
    path = Path(record) / "meta.json"
    data = read_object(path)
    sessions = data.get("sessions", [])
    if not isinstance(sessions, list) or not all(isinstance(s, dict) for s in sessions):
        raise RecordError(path, "'sessions' is not a list of objects")
    return data


def check_episodes(
    path: Path, frame: Any, metrics: Iterable[Any], columns: Iterable[str], rows: int | None = None
) -> None:
    """An episode table as the task writes it: its ``columns`` (``tasks/contract.py``),
    ``rows`` rows (the summary's count), and each metric in its kind's range (a rate in
    [0, 1], a ratio >= 0, a count a whole number >= 0, none NaN; a value numeric, NaN where
    the episode did not measure it)."""
    import numpy as np
    import pandas as pd

    missing = [c for c in columns if c not in frame.columns]
    if missing:
        shown = ", ".join(missing[:4]) + (", ..." if len(missing) > 4 else "")
        raise RecordError(path, f"not an episode table of its task: no column {shown}")
    if rows is not None and len(frame) != rows:
        raise RecordError(path, f"{len(frame)} episode rows where summary.json counts {rows}")
    for metric in metrics:
        col = frame[metric.name]
        boolean = pd.api.types.is_bool_dtype(col)
        if not pd.api.types.is_numeric_dtype(col) or (boolean and metric.kind != "rate"):
            raise RecordError(path, f"column '{metric.name}' is not numeric")
        values = col.to_numpy(dtype=float)
        if metric.kind != "value" and np.isnan(values).any():  # (a value may be unmeasured)
            raise RecordError(path, f"column '{metric.name}' holds NaN")
        bad = {
            "rate": (values < 0) | (values > 1),
            "ratio": (values < 0) | ~np.isfinite(values),
            "count": (values < 0) | (values != np.floor(values)),
        }.get(metric.kind)
        if bad is not None and bad.any():
            rule = {
                "rate": "in [0, 1]",
                "ratio": "a finite number >= 0",
                "count": "a whole number >= 0",
            }[metric.kind]
            raise RecordError(
                path,
                f"column '{metric.name}' has {int(bad.sum())} value(s) "
                f"not {rule}, e.g. {values[bad][0]:g}",
            )


def read_episodes(
    record: Path, task_cls: Any, columns: Iterable[str], rows: int | None = None
) -> Any:
    """``episodes.parquet`` of ``record``, checked against the task class's ``METRICS``
    and its evaluation rows' ``columns`` (``tasks.contract.columns``)."""
    import pandas as pd

    path = Path(record) / "episodes.parquet"
    try:
        frame = pd.read_parquet(path)
    except (OSError, ValueError, TypeError, KeyError) as err:
        raise RecordError(path, f"not a parquet table: {reason(err)}") from None
    except Exception as err:  # pyarrow's own errors for garbled files
        if type(err).__module__.startswith(("pyarrow", "fastparquet")):
            raise RecordError(path, f"not a parquet table: {reason(err)}") from None
        raise
    check_episodes(path, frame, task_cls.METRICS, columns, rows)
    return frame
