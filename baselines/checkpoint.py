"""Trainer checkpoints: atomic writes, and clear errors for corrupt or mismatched files.

A checkpoint is a ``torch.save`` dict with a format tag, the run's identity and resolved
config, the policy's state dict and whatever the trainer needs to resume (optimizer,
step counters, RNG states). Loading checks the tag, the identity and the state-dict
keys/shapes before anything is applied, so a file from another run, another agent or a
truncated write is a one-line :class:`~benchmark.core.errors.UsageError`.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from benchmark.core.errors import UsageError, reason
from benchmark.core.runs import atomic_write_bytes

FORMAT = "fgbench-checkpoint-v1"
CHECKPOINT_IDENTITY = ("task", "agent", "trainer")


def save(path: Path, *, config: dict[str, Any], policy: torch.nn.Module, **state: Any) -> None:
    payload = {
        "format": FORMAT,
        "identity": {k: config[k] for k in CHECKPOINT_IDENTITY},
        "config": config,
        "policy": policy.state_dict(),
        **state,
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write_bytes(path, buf.getvalue())


def load(path: Path, *, expect: dict[str, Any] | None = None) -> dict[str, Any]:
    """Read a checkpoint; ``expect`` (a config dict) must match its identity."""
    if not path.exists():
        raise UsageError(f"checkpoint {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=False)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, OSError) as err:
        raise UsageError(
            f"checkpoint {path} is corrupt or truncated ({reason(err)}); rerun with "
            "--overwrite to train this run from the start"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise UsageError(f"checkpoint {path} is not an fgbench checkpoint ({FORMAT})")
    if expect is not None:
        got = payload["identity"]
        diff = [
            f"{k}: {got.get(k)!r} != {expect[k]!r}"
            for k in CHECKPOINT_IDENTITY
            if got.get(k) != expect[k]
        ]
        if diff:
            raise UsageError(f"checkpoint {path} belongs to another run ({'; '.join(diff)})")
    return payload


def load_policy_state(policy: torch.nn.Module, state: dict[str, torch.Tensor], path: Path) -> None:
    """``load_state_dict`` with a one-line error naming the mismatched keys."""
    own = policy.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = sorted(k for k in set(own) & set(state) if own[k].shape != state[k].shape)
    if missing or unexpected or shapes:
        parts = []
        for label, keys in (("missing", missing), ("unexpected", unexpected), ("shape", shapes)):
            if keys:
                parts.append(f"{label} {', '.join(keys[:3])}{' ...' if len(keys) > 3 else ''}")
        raise UsageError(f"checkpoint {path} does not fit this agent ({'; '.join(parts)})")
    policy.load_state_dict(state)
