"""Trained policies as artifacts: ``model.safetensors`` + ``config.json`` (no pickled code).

A finished learned run's policy is exported from its checkpoint into a folder in the
layout of a Hugging Face Hub model, as lerobot's ``PreTrainedPolicy.save_pretrained``
writes one (``config.json`` beside ``model.safetensors``), with a ``README.md`` model card:

``config.json``         what rebuilds the policy (agent, variant, build keywords, the
                        observation and action spaces as JSON), how it decodes (greedy or
                        sampled, temperature, class-weight offset), the run's resolved
                        config and where it came from (run, commit, checkpoint SHA-256)
``model.safetensors``   the state dict (weights and buffers), float16 or float32

Loading reads JSON and safetensors only, never ``torch.load`` or pickle, so a model from
elsewhere cannot run code (:func:`load_policy`). ``benchmark export`` writes these
folders (``results/models/<run>/``) and ``benchmark eval --model DIR`` evaluates one.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch

from benchmark.core.errors import UsageError, reason
from benchmark.core.registry import resolve_agent
from benchmark.core.runs import atomic_write_bytes

FORMAT = "fgbench-model-v1"
DTYPES = {"float16": torch.float16, "float32": torch.float32}


def spaces_to_json(obs_space: gymnasium.spaces.Dict, action_space: Any) -> dict[str, Any]:
    """The observation ``Dict`` of uint8 ``Box``es and the ``Discrete`` action space as JSON.

    >>> from gymnasium import spaces
    >>> obs = spaces.Dict({"rgb": spaces.Box(0, 255, (8, 8, 3), np.uint8)})
    >>> spaces_to_json(obs, spaces.Discrete(4))["observation"]["rgb"]
    {'shape': [8, 8, 3], 'dtype': 'uint8', 'low': 0, 'high': 255}
    """
    out = {}
    for key, box in obs_space.spaces.items():
        low, high = np.unique(box.low), np.unique(box.high)
        if not isinstance(box, gymnasium.spaces.Box) or len(low) != 1 or len(high) != 1:
            raise ValueError(f"observation '{key}': only Boxes with one low and high export")
        out[key] = {
            "shape": list(box.shape),
            "dtype": str(box.dtype),
            "low": low[0].item(),
            "high": high[0].item(),
        }
    if not isinstance(action_space, gymnasium.spaces.Discrete):
        raise ValueError(f"only Discrete action spaces export, not {action_space}")
    return {"observation": out, "actions": int(action_space.n)}


def spaces_from_json(data: dict[str, Any]) -> tuple[gymnasium.spaces.Dict, Any]:
    """The inverse of :func:`spaces_to_json`."""
    obs = gymnasium.spaces.Dict(
        {
            key: gymnasium.spaces.Box(
                box["low"], box["high"], tuple(box["shape"]), np.dtype(box["dtype"])
            )
            for key, box in data["observation"].items()
        }
    )
    return obs, gymnasium.spaces.Discrete(int(data["actions"]))


def export(
    payload: dict[str, Any], out_dir: Path, *, dtype: str, card: str, source: dict[str, Any]
) -> Path:
    """Write ``payload``'s policy (a checkpoint's, ``baselines/checkpoint.py``) to
    ``out_dir`` in ``dtype`` (floating tensors only; integer buffers stay as they are)."""
    from safetensors.torch import save

    if dtype not in DTYPES:
        raise UsageError(f"unknown model dtype '{dtype}'; valid dtypes: {', '.join(DTYPES)}")
    cfg = payload["config"]
    spec, variant = resolve_agent(cfg["agent"])
    policy = _rebuilt(spec.name, variant, payload)
    params = {name for name, _ in policy.named_parameters()}
    # parameters in ``dtype``; buffers (running statistics, their sample counts, which
    # overflow float16) stay as trained
    state = {
        k: (v.to(DTYPES[dtype]) if k in params and v.is_floating_point() else v).contiguous()
        for k, v in payload["policy"].items()
    }
    config = {
        "format": FORMAT,
        "type": f"fgbench-{spec.name}",
        "agent": cfg["agent"],
        "family": spec.name,
        "variant": variant,
        "task": cfg["task"],
        "trainer": cfg["trainer"],
        "profile": cfg["profile"],
        "seed": cfg["seed"],
        "build_kwargs": payload.get("build_kwargs", {}),
        "spaces": spaces_to_json(*payload["spaces"]),
        "class_weights": payload.get("class_weights"),
        "dtype": dtype,
        "parameters": int(sum(p.numel() for p in policy.parameters())),
        "source": source,
        "run_config": cfg,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out_dir / "model.safetensors", save(state, metadata={"format": FORMAT}))
    atomic_write_bytes(out_dir / "README.md", card.encode())
    data = json.dumps(config, indent=2, sort_keys=True, default=str) + "\n"
    atomic_write_bytes(out_dir / "config.json", data.encode())  # last: the folder is complete
    return out_dir


def _rebuilt(family: str, variant: str, payload: dict[str, Any]):
    """The checkpoint's policy rebuilt from its spaces as exported (which checks that they
    rebuild it) with its weights."""
    from baselines import checkpoint as ckpt
    from baselines.agents import build

    obs_space, action_space = spaces_from_json(spaces_to_json(*payload["spaces"]))
    policy = build(
        family, variant, obs_space, action_space, **payload.get("build_kwargs", {}), device="cpu"
    )
    ckpt.load_policy_state(policy, payload["policy"], Path("checkpoint.pt"))
    return policy


def read_config(model_dir: Path) -> dict[str, Any]:
    """A model folder's ``config.json``, checked (one-line errors)."""
    path = Path(model_dir) / "config.json"
    if not path.exists():
        raise UsageError(
            f"no model at {model_dir} (no config.json; 'benchmark export --run RUN' writes one)"
        )
    try:
        config = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise UsageError(f"model config {path} is unreadable ({reason(err)})") from None
    if not isinstance(config, dict) or config.get("format") != FORMAT:
        raise UsageError(f"{path} is not an fgbench model config ({FORMAT})")
    return config


def load_policy(model_dir: Path, device: str | None = None):
    """The policy of a model folder (float32 weights, eval mode; on ``device``, default
    CUDA when present) and its config."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    from baselines import checkpoint as ckpt
    from baselines.agents import build

    config = read_config(model_dir)
    weights = Path(model_dir) / "model.safetensors"
    try:
        state = load_file(str(weights), device="cpu")
    except (OSError, SafetensorError) as err:
        raise UsageError(
            f"model weights {weights} are missing or corrupt ({reason(err)})"
        ) from None
    obs_space, action_space = spaces_from_json(config["spaces"])
    where = {"device": device} if device is not None else {}
    policy = build(
        config["family"],
        config["variant"],
        obs_space,
        action_space,
        **config.get("build_kwargs", {}),
        **where,
    )
    own = policy.state_dict()
    state = {k: v.to(own[k].dtype) if k in own else v for k, v in state.items()}
    ckpt.load_policy_state(policy, state, weights)
    return policy.eval(), config


def load_agent(
    model_dir: str | Path,
    deterministic: bool = True,
    seed: int = 0,
    temperature: float = 1.0,
    undo_class_weighting: bool = False,
    compute: dict | None = None,
):
    """A model folder's policy behind the evaluator's Agent protocol (a picklable factory
    for evaluation workers, as ``baselines.policy_agent.load_agent`` for a checkpoint)."""
    from baselines.policy_agent import agent_in, class_weight_offset

    policy, config = load_policy(Path(model_dir))
    offset = class_weight_offset(config.get("class_weights")) if undo_class_weighting else None
    return agent_in(policy, compute, deterministic, seed, temperature, offset)
