"""Demonstrations as LeRobotDataset v3.0 (lerobot 0.4.4), written and read fully offline.

One frame per environment step: ``observation.image`` (the current RGB view; panoramic
views side by side), ``observation.goal`` (the goal image), ``action`` (the expert's label)
and ``executed_action`` (what was actually done: the same for oracle demos, the policy's
choice for DAgger rollouts, so the previous-action input sees what really happened).
Images are stored with dtype "image" (PNG inside parquet): lerobot's video path needs
system FFmpeg (REFERENCE.md 7). ``finalize()`` is required or the parquet footers are
missing. ``HF_HUB_OFFLINE=1`` keeps lerobot from reaching for the hub.

Training reads a dataset once through lerobot's loader (``LeRobotDataset`` +
``torch.utils.data.DataLoader``) into uint8 tensors in memory (64x64 frames: ~25 KB each),
then samples episode chunks from memory: PNG decoding would otherwise cap BC at the
~500 frames/s measured here.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmark.errors import UsageError

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_DISABLE_PROGRESS_BARS", "1")  # one bar per command is ours
FPS = 10  # navigation runs at no fixed rate; lerobot needs one for timestamps


def _flatten_views(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) stays; panoramic (V, H, W, 3) -> (H, V*W, 3) side by side."""
    return rgb if rgb.ndim == 3 else np.concatenate(list(rgb), axis=1)


def features(rgb_shape: tuple[int, ...], goal_shape: tuple[int, ...]) -> dict[str, Any]:
    h, w = (
        (rgb_shape[0], rgb_shape[1])
        if len(rgb_shape) == 3
        else (rgb_shape[1], rgb_shape[0] * rgb_shape[2])
    )
    image = {"dtype": "image", "names": ["height", "width", "channel"]}
    return {
        "observation.image": {**image, "shape": (h, w, 3)},
        "observation.goal": {**image, "shape": tuple(goal_shape)},
        "action": {"dtype": "int64", "shape": (1,), "names": None},
        "executed_action": {"dtype": "int64", "shape": (1,), "names": None},
    }


class DemoWriter:
    """Append episodes to a new LeRobotDataset at ``root`` (refuses to clobber one)."""

    def __init__(self, root: Path, repo_id: str, rgb_shape, goal_shape, *, overwrite=False):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        root = Path(root)
        if root.exists():
            if not overwrite:
                raise UsageError(f"demonstration dataset {root} exists; pass overwrite to replace")
            shutil.rmtree(root)
        root.parent.mkdir(parents=True, exist_ok=True)
        self.dataset = LeRobotDataset.create(
            repo_id=repo_id, fps=FPS, root=root, features=features(rgb_shape, goal_shape),
            use_videos=False,
        )  # fmt: skip
        self.frames = 0
        self.episodes = 0

    def add(self, obs: dict[str, np.ndarray], label: int, executed: int, task: str) -> None:
        self.dataset.add_frame(
            {
                "observation.image": _flatten_views(np.asarray(obs["rgb"])),
                "observation.goal": np.asarray(obs["imagegoal"]),
                "action": np.array([label], dtype=np.int64),
                "executed_action": np.array([executed], dtype=np.int64),
                "task": task,
            }
        )
        self.frames += 1

    def end_episode(self) -> None:
        self.dataset.save_episode()
        self.episodes += 1

    def finalize(self) -> None:
        self.dataset.finalize()


@dataclass
class DemoTensors:
    """A whole dataset in memory: frames in episode order and episode boundaries."""

    rgb: torch.Tensor  # (N, H, W', 3) uint8
    goal: torch.Tensor  # (N, H, W, 3) uint8
    action: torch.Tensor  # (N,) long, expert labels
    executed: torch.Tensor  # (N,) long
    starts: torch.Tensor  # (E,) first frame of each episode
    lengths: torch.Tensor  # (E,)

    @staticmethod
    def cat(parts: list[DemoTensors]) -> DemoTensors:
        offsets = np.cumsum([0] + [len(p.action) for p in parts[:-1]])
        return DemoTensors(
            torch.cat([p.rgb for p in parts]), torch.cat([p.goal for p in parts]),
            torch.cat([p.action for p in parts]), torch.cat([p.executed for p in parts]),
            torch.cat([p.starts + int(o) for p, o in zip(parts, offsets, strict=True)]),
            torch.cat([p.lengths for p in parts]),
        )  # fmt: skip


def load(root: Path, repo_id: str, *, workers: int = 0, batch_size: int = 64) -> DemoTensors:
    """Read a LeRobotDataset through lerobot's loader into :class:`DemoTensors`; a
    directory of shards (``shard-0``, ``shard-1``, ..., one LeRobotDataset each, written
    by parallel recorders) is read shard by shard, in order."""
    root = Path(root)
    shards = sorted(root.glob("shard-*"), key=lambda p: int(p.name.split("-")[1]))
    if shards:
        return DemoTensors.cat([_load_one(p, repo_id, workers, batch_size) for p in shards])
    return _load_one(root, repo_id, workers, batch_size)


def _load_one(root: Path, repo_id: str, workers: int, batch_size: int) -> DemoTensors:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if not (root / "meta" / "info.json").exists():
        raise UsageError(f"no demonstration dataset at {root} (record one with 'benchmark demos')")
    try:
        ds = LeRobotDataset(repo_id, root=root)
    except Exception as err:  # noqa: BLE001 - lerobot raises many types for a bad dataset
        raise UsageError(f"demonstration dataset {root} is unreadable ({err})") from None
    loader = torch.utils.data.DataLoader(ds, batch_size=batch_size, num_workers=workers)
    cols: dict[str, list[torch.Tensor]] = {k: [] for k in ("rgb", "goal", "a", "x", "ep")}
    for batch in loader:
        cols["rgb"].append(_to_uint8(batch["observation.image"]))
        cols["goal"].append(_to_uint8(batch["observation.goal"]))
        cols["a"].append(batch["action"].reshape(-1).long())
        cols["x"].append(batch["executed_action"].reshape(-1).long())
        cols["ep"].append(batch["episode_index"].reshape(-1).long())
    ep = torch.cat(cols["ep"])
    change = torch.ones(len(ep), dtype=torch.bool)
    change[1:] = ep[1:] != ep[:-1]
    starts = change.nonzero().squeeze(1)
    lengths = torch.diff(torch.cat([starts, torch.tensor([len(ep)])]))
    return DemoTensors(
        torch.cat(cols["rgb"]), torch.cat(cols["goal"]), torch.cat(cols["a"]),
        torch.cat(cols["x"]), starts, lengths,
    )  # fmt: skip


def _to_uint8(images: torch.Tensor) -> torch.Tensor:
    # lerobot returns images as float CHW in [0, 1]; the policies take uint8 HWC.
    return (images * 255.0).round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).contiguous()
