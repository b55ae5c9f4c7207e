"""Evaluating a model folder (``baselines/models.py``) and comparing it with its run's record.

``benchmark eval --model DIR`` evaluates a shipped model without its run directory, under
its run's evaluation settings (``--set eval.*`` may change them), and says how many of
the episodes it ran are identical to the ones its run recorded (when that record is
here): the check that a model is the policy behind a table's cell. ``benchmark export``
uses the same comparison to decide whether float16 weights may stand for the run.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import pandas as pd

from benchmark.core import config as config_mod
from benchmark.core.errors import UsageError

#: What identifies an evaluation episode across records.
KEY = ("dataset", "split", "difficulty", "episode_id", "control")


def model_config(model_dir: Path) -> config_mod.RunConfig:
    """The resolved config of the run a model folder was exported from."""
    from baselines.models import read_config

    data = read_config(model_dir)
    try:
        return config_mod.from_dict(data["run_config"])
    except (KeyError, TypeError, ValueError, UsageError) as err:
        raise UsageError(f"model {model_dir}: its run_config is unreadable ({err})") from None


def make_agent(model_dir: Path, cfg: config_mod.RunConfig):
    """A picklable factory of the model's agent, decoding as ``cfg`` says."""
    from baselines.models import load_agent
    from baselines.policy_agent import decoding

    return functools.partial(load_agent, str(model_dir), seed=cfg.seed, **decoding(cfg))


def evaluate(model_dir: Path, cfg: config_mod.RunConfig, *, controls: tuple[str, ...] = (),
             progress: bool = True) -> pd.DataFrame:  # fmt: skip
    """The model's episodes under ``cfg`` (its task, splits and evaluation settings)."""
    from benchmark import evaluation
    from benchmark.core.registry import TASKS

    task = TASKS.get(cfg.task)
    TASKS.load(task.name)
    return evaluation.evaluate_with_controls(cfg, task, make_agent(model_dir, cfg),
                                             controls=controls, progress=progress)  # fmt: skip


def compare(new: pd.DataFrame, recorded: pd.DataFrame) -> tuple[int, int, list[str]]:
    """``(identical, compared, differing episode ids)``: each new episode against the
    recorded one of the same key, on every metric column both have (exactly; NaN equals
    NaN). A new episode with no recorded counterpart is not compared."""
    keys = [k for k in KEY if k in new and k in recorded]
    rec, new = (f.assign(control=f["control"].fillna("")) if "control" in f else f
                for f in (recorded, new))  # fmt: skip
    metrics = [c for c in new.columns if c in rec.columns and c not in (*KEY, "task", "scene_id")]
    merged = new.merge(rec, on=keys, how="inner", suffixes=("", "_rec"))
    same = pd.Series(True, index=merged.index)
    for m in metrics:
        a, b = merged[m], merged[f"{m}_rec"]
        same &= (a == b) | (a.isna() & b.isna())
    return int(same.sum()), len(merged), merged.loc[~same, "episode_id"].astype(str).tolist()


def replay(model_dir: Path, cfg: config_mod.RunConfig, recorded: pd.DataFrame, per_level: int,
           *, progress: bool = True) -> tuple[int, int]:  # fmt: skip
    """Evaluate the model on the first ``per_level`` episodes per difficulty of ``cfg``'s
    evaluation splits, no controls, and compare them with ``recorded``."""
    short = dataclasses.replace(cfg, eval=dataclasses.replace(
        cfg.eval, episodes_per_difficulty=min(per_level, cfg.eval.episodes_per_difficulty),
        controls=()))  # fmt: skip
    identical, compared, _ = compare(evaluate(model_dir, short, progress=progress), recorded)
    return identical, compared
