"""Evaluation records (``results/evals/<run>__on__<task>__<splits>/``) and the runs they
come from: which run ``--run`` names, its stored config read back, a checkpoint's SHA-256,
an evaluation record's name, and which splits a run already has episodes of.

``benchmark eval``, ``export``, ``activation-maps`` and the sweep share these; they sit
here so that no command imports another.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from benchmark.core import config as config_mod
from benchmark.core import records
from benchmark.core.errors import UsageError, reason
from benchmark.core.values import parse_set_args


def source_run(text: str) -> Path:
    """The run directory named by ``--run``: a path, or an id under ``results/runs/``."""
    from benchmark.core.runs import results_root

    if not text.strip():
        raise UsageError("--run is empty; name a run id or a run directory ('benchmark runs')")
    path = Path(text).resolve() if Path(text).is_dir() else Path(text)
    if path.is_dir() and not (path / "config.json").exists() and path.parent.name != "runs":
        raise UsageError(
            f"{text} ({path}) is not a run directory (no config.json); name a "
            "run id or a run's directory ('benchmark runs')"
        )
    if not path.is_dir():
        path = results_root() / "runs" / text
    if not path.is_dir():
        runs = results_root() / "runs"
        known = (
            sorted(p.name for p in runs.iterdir() if p.is_dir() and not p.name.startswith("."))
            if runs.is_dir()
            else []
        )
        shown = ", ".join(known[:8]) + (", ..." if len(known) > 8 else "")
        raise UsageError(
            f"no run '{text}' (a run directory or an id under {runs}"
            + (f"; recorded: {shown})" if shown else ")")
        )
    if (path / "source.json").exists():
        raise UsageError(
            f"{path} is an evaluation record, not a run; pass the run it "
            "evaluated (its source.json names it)"
        )
    if not (path / "summary.json").exists():
        raise UsageError(
            f"run {path.name} is not finished (no summary.json); finish it with "
            "'benchmark run ... --resume' first"
        )
    return path


def read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict):
            raise ValueError("not a JSON object")
        return data
    except (OSError, ValueError) as err:
        raise UsageError(
            f"{path} is unreadable ({reason(err)}); repair it, or rerun its run with --overwrite"
        ) from None


def stored_config(path: Path) -> config_mod.RunConfig:
    """The run's resolved config, read back (``benchmark/core/records.py``) and rebuilt
    with every field's type checked (``config.from_dict``)."""
    try:
        return config_mod.from_dict(records.read_config(path))
    except records.RecordError as err:
        raise UsageError(
            f"run {path.name}: {err.path} is unreadable ({err.why}); repair it, "
            "or rerun its run with --overwrite"
        ) from None
    except (ValueError, KeyError, TypeError, AttributeError, UsageError) as err:
        raise UsageError(
            f"run {path.name}: {path / 'config.json'} is unreadable "
            f"({reason(err)}); repair it, or rerun its run with --overwrite"
        ) from None


def checkpoint_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def record_name(
    src_id: str,
    cfg: config_mod.RunConfig,
    splits: list[tuple[str, str]],
    changed: dict[str, Any] | None = None,
) -> str:
    """``<run>__on__<task>__<splits>``, and ``__set-<hash>`` for an evaluation with
    ``eval.*`` overrides other than its splits (``changed``: :func:`own_overrides`)."""
    from benchmark.core.runs import overrides_tag

    tag = "+".join(f"{d}-{s}" for d, s in splits)
    extra = overrides_tag(changed or {})
    return f"{src_id}__on__{cfg.task}__{tag}" + (f"__{extra}" if extra else "")


def own_overrides(
    cfg: config_mod.RunConfig, sets: list[str], base: config_mod.RunConfig
) -> dict[str, Any]:
    """The evaluation's ``--set`` keys whose value differs from what the run's own settings
    give (``base``: the evaluation without ``--set``), less ``eval.splits`` (its name holds
    them) and execution keys, with their resolved values: what makes it another
    evaluation."""
    from benchmark.core.runs import EXECUTION_KEYS

    flat, then = (
        config_mod.flatten(json.loads(json.dumps(config_mod.to_dict(c)))) for c in (cfg, base)
    )
    keys = parse_set_args(sets)
    return {
        k: flat.get(k)
        for k in sorted(keys)
        if k != "eval.splits" and k not in EXECUTION_KEYS and flat.get(k) != then.get(k)
    }


def covered(
    path: Path, task: str, src_task: str, evals: Path, name: str, own: dict[str, Any] | None = None
) -> set[str]:
    """The 'dataset/split's of ``task`` that run ``path`` already has episodes of: its own
    record (if ``task`` is its task) and its other finished evaluation records, of those
    made with the same ``eval.*`` overrides of their own as ``own`` (the tables keep
    evaluations of other settings apart). A new record may not repeat them (the tables
    would count those episodes twice)."""
    from benchmark.core.runs import provenance

    summaries = [path / "summary.json"] if task == src_task and not own else []
    prefix = f"{path.name}__on__{task}__"
    # what every record of the run carries (its own overrides), then this evaluation's
    wanted = {**provenance(path).overrides, **(own or {})}
    summaries += [
        p
        for p in sorted(evals.glob(f"{prefix}*/summary.json"))
        if evals.is_dir()
        and p.parent.name != name
        and not stale_record(p.parent)
        and provenance(p.parent).overrides == wanted
    ]
    out: set[str] = set()
    for summary in summaries:
        for agg in read_json(summary).get("aggregates", []):
            if isinstance(agg, dict) and "dataset" in agg and "split" in agg:
                out.add(f"{agg['dataset']}/{agg['split']}")
    return out


def stale_record(record: Path) -> bool:
    """Whether an evaluation record is of an earlier training of its run (the tables skip
    it, so it covers nothing)."""
    from benchmark.report.loading import stale_reason

    try:
        source = json.loads((record / "source.json").read_text())
    except (OSError, ValueError):
        return False
    return (
        isinstance(source, dict) and stale_reason(source, record.parent.parent / "runs") is not None
    )
