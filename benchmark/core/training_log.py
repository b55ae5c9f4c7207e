"""Training curves as TensorBoard event files (and, when asked, Weights & Biases).

Every trainer writes its curve through :meth:`benchmark.core.runs.Run.append_curve` (PPO and
DD-PPO's rank 0 per log interval, BC and DAgger per epoch, each demonstration or DAgger
recording once), so this is the one place that mirrors those rows into TensorBoard:
``<run dir>/tb/`` holds the run's event files (git-ignored), and ::

    tensorboard --logdir results/runs

shows every run's curves. A row's numbers go under ``<group>/<column>``: the group is
the row's ``stage`` (``bc``, ``dagger1``, ``record-demos``, ...) or ``ppo`` for PPO's rows;
the x axis is PPO's ``step`` (environment steps) and otherwise the row's index in
``curve.csv``, so the imitation stages line up one after another. A run's writer stays
open and is flushed after every row (an open file follows its directory when a
replacement record takes the old one's place, the next row opens a file in the new place).

Weights & Biases is optional and never required: with ``FGBENCH_WANDB=1`` in the
environment and the ``wandb`` package installed, each run's rows are logged to the
project ``$FGBENCH_WANDB_PROJECT`` (default ``fgprompt-bench``) under the run's id, in
wandb's own mode (``WANDB_MODE=offline`` keeps it on disk). Logging never changes what a
run computes, so it is not part of the run's identity.
"""

from __future__ import annotations

import atexit
import contextlib
import math
import os
import warnings
from pathlib import Path
from typing import Any

#: The event-file folder inside a run directory.
TB_DIR = "tb"

_WANDB: dict[str, Any] = {}
_WRITERS: dict[tuple[int, str], tuple[str, Any]] = {}


def close() -> None:
    """Close this process's event files (at exit; a run that ends early keeps what it
    flushed)."""
    for key in list(_WRITERS):
        _close(_WRITERS.pop(key)[1])


def _close(writer: Any) -> None:
    with contextlib.suppress(OSError):  # its folder moved or went; every row was flushed
        writer.close()


atexit.register(close)


def scalars(row: dict[str, Any]) -> dict[str, float]:
    """The row's finite numbers, tagged ``<group>/<column>`` (text and NaN are left out)."""
    group = str(row.get("stage") or ("ppo" if "step" in row else "train"))
    out = {}
    for key, value in row.items():
        if key in ("stage", "step") or isinstance(value, bool | str) or value is None:
            continue
        try:
            number = float(value)
        except (TypeError, ValueError):
            continue
        if math.isfinite(number):
            out[f"{group}/{key}"] = number
    return out


def log_row(run_dir: Path, row: dict[str, Any], index: int, run_id: str = "") -> None:
    """Write ``row`` (the ``index``-th row of the run's curve) to TensorBoard and, if
    enabled, to Weights & Biases."""
    values = scalars(row)
    if not values:
        return
    from torch.utils.tensorboard import SummaryWriter  # torch: imported when first needed

    step = int(row["step"]) if _is_number(row.get("step")) else index
    key, log_dir = (os.getpid(), run_id or str(run_dir)), str(Path(run_dir) / TB_DIR)
    if key in _WRITERS and _WRITERS[key][0] != log_dir:  # the record moved (a swap)
        _close(_WRITERS.pop(key)[1])
    if key not in _WRITERS:  # one event file per run, directory and process
        _WRITERS[key] = (log_dir, SummaryWriter(log_dir=log_dir))
    writer = _WRITERS[key][1]
    for tag, value in values.items():
        writer.add_scalar(tag, value, global_step=step)
    writer.flush()
    if os.environ.get("FGBENCH_WANDB") == "1":
        _wandb_log(run_dir, run_id or Path(run_dir).name, values, step)


def _is_number(value: Any) -> bool:
    try:
        return value is not None and math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def _wandb_log(run_dir: Path, run_id: str, values: dict[str, float], step: int) -> None:
    try:
        import wandb
    except ImportError:
        if "missing" not in _WANDB:
            _WANDB["missing"] = True
            warnings.warn("FGBENCH_WANDB=1 but wandb is not installed: not logged", stacklevel=2)
        return
    if run_id not in _WANDB:
        project = os.environ.get("FGBENCH_WANDB_PROJECT", "fgprompt-bench")
        _WANDB[run_id] = wandb.init(
            project=project, name=run_id, id=run_id.replace("/", "-")[-128:], dir=str(run_dir),
            resume="allow", reinit=True,
        )  # fmt: skip
    _WANDB[run_id].log(values, step=step)
