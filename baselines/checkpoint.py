"""Trainer checkpoints: atomic writes, and clear errors for corrupt or mismatched files.

A checkpoint is a ``torch.save`` dict with a format tag, the run's identity and resolved
config, the policy's state dict and whatever the trainer needs to resume (optimizer,
step counters, RNG states). Loading checks the tag, the identity and the state-dict
keys/shapes before anything is applied, so a file from another run, another agent or a
truncated write is a one-line :class:`~benchmark.core.errors.UsageError`.

Loading never runs code that a file carries: ``torch.load(..., weights_only=True)``
unpickles tensors, containers and numbers, plus the few types the suite itself stores
(:data:`SAFE_TYPES`: the gymnasium spaces of the policy's observations and actions and the
numpy arrays inside them). A pickle that asks for anything else (a function to call on
load, any other class) is refused with one line before any of it runs.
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


def _safe_types() -> list[Any]:
    """What a checkpoint's ``spaces`` entry unpickles to, beyond tensors and containers."""
    import gymnasium
    import numpy as np

    multiarray = np._core.multiarray  # numpy >= 2 (the suite's pin)
    dtypes = [type(np.dtype(t)) for t in ("uint8", "int64", "float32", "float64", "bool")]
    return [
        gymnasium.spaces.Box,
        gymnasium.spaces.Dict,
        gymnasium.spaces.Discrete,
        np.ndarray,
        np.dtype,
        multiarray._reconstruct,
        multiarray.scalar,
        *dtypes,
    ]


SAFE_TYPES = _safe_types()


def _without_rng(spaces: Any) -> Any:
    """A copy of gymnasium spaces without their random generators (a seeded space pickles
    its numpy ``Generator``, which is no type a checkpoint needs: :data:`SAFE_TYPES`)."""
    import copy

    import gymnasium

    out = copy.deepcopy(spaces)
    todo = list(out) if isinstance(out, tuple | list) else [out]
    while todo:
        space = todo.pop()
        if isinstance(space, gymnasium.spaces.Space):
            space._np_random = None
        if isinstance(space, gymnasium.spaces.Dict):
            todo.extend(space.spaces.values())
    return out


def save(path: Path, *, config: dict[str, Any], policy: torch.nn.Module, **state: Any) -> None:
    if "spaces" in state:
        state["spaces"] = _without_rng(state["spaces"])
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
        with torch.serialization.safe_globals(SAFE_TYPES):
            payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        if "Weights only load failed" not in str(err):
            raise UsageError(
                f"checkpoint {path} is corrupt or truncated ({reason(err)}); rerun "
                "with --overwrite to train this run from the start"
            ) from None
        what = _unsafe(path)
        raise UsageError(
            f"checkpoint {path} holds {what}, which is not among the types the suite saves; "
            "refused without loading it (unpickling it could run code). Use a checkpoint the "
            "suite wrote, or retrain with --overwrite"
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError) as err:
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


def _unsafe(path: Path) -> str:
    try:
        names = torch.serialization.get_unsafe_globals_in_checkpoint(path)
    except Exception:  # noqa: BLE001 - only for the message
        names = []
    names = [n for n in names if n not in {f"{t.__module__}.{t.__qualname__}" for t in SAFE_TYPES}]
    return (
        f"'{names[0]}'" + (f" and {len(names) - 1} more" if len(names) > 1 else "")
        if names
        else "objects"
    )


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
