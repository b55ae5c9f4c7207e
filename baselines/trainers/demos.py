"""Demonstrations as LeRobotDataset v3.0 (lerobot 0.4.4), written and read fully offline.

One frame per environment step: ``observation.image`` (the current RGB view; panoramic
views side by side), ``observation.goal`` (the goal image), ``action`` (the expert's label)
and ``executed_action`` (what was actually done: the same for oracle demos, the policy's
choice for DAgger rollouts, so the previous-action input sees what really happened).
Images are stored with dtype "image" (PNG inside parquet): lerobot's video path needs
system FFmpeg. ``demo_writer.DemoWriter`` writes them (``finalize()`` is required or the
parquet footers are missing); ``HF_HUB_OFFLINE=1`` keeps lerobot from reaching for the hub.

Training opens a dataset with lerobot (``LeRobotDataset``, which checks its metadata and
files) and reads its frame table once into uint8 tensors in memory (64x64 frames: ~25 KB
each), decoding the PNGs with OpenCV in a thread pool (~6,000 frames/s here; lerobot's
per-item ``__getitem__`` + ``DataLoader`` path decoded ~650 frames/s, 100 s for a mini
run's demos), then samples episode chunks from memory.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from baselines.trainers.demo_writer import FPS, DemoWriter, features
from benchmark.core.errors import UsageError, reason

__all__ = ["FPS", "DemoTensors", "DemoWriter", "features", "load"]


@dataclass
class DemoTensors:
    """A whole dataset in memory: frames in episode order and episode boundaries."""

    rgb: torch.Tensor  # (N, H, W, 3) or, panoramic, (N, V, H, W, 3) uint8
    goal: torch.Tensor  # (N, H, W, 3) uint8
    action: torch.Tensor  # (N,) long, expert labels
    executed: torch.Tensor  # (N,) long
    starts: torch.Tensor  # (E,) first frame of each episode
    lengths: torch.Tensor  # (E,)

    @staticmethod
    def cat(parts: list[DemoTensors]) -> DemoTensors:
        offsets = np.cumsum([0] + [len(p.action) for p in parts[:-1]])
        return DemoTensors(
            torch.cat([p.rgb for p in parts]),
            torch.cat([p.goal for p in parts]),
            torch.cat([p.action for p in parts]),
            torch.cat([p.executed for p in parts]),
            torch.cat([p.starts + int(o) for p, o in zip(parts, offsets, strict=True)]),
            torch.cat([p.lengths for p in parts]),
        )


def load(root: Path, repo_id: str, views: int = 1) -> DemoTensors:
    """Read a LeRobotDataset into :class:`DemoTensors`; a directory of shards
    (``shard-0``, ``shard-1``, ..., one LeRobotDataset each, written by parallel recorders)
    is read shard by shard, in order. ``views`` > 1: the frames hold that many camera views
    side by side (``demo_writer._flatten_views``); they come back as the environment's
    (N, V, H, W, 3), a view of the same memory."""
    root = Path(root)
    shards = sorted(root.glob("shard-*"), key=lambda p: int(p.name.split("-")[1]))
    if shards:
        data = DemoTensors.cat([_load_one(p, repo_id) for p in shards])
    else:
        data = _load_one(root, repo_id)
    if views > 1:
        n, h, width, c = data.rgb.shape
        data.rgb = data.rgb.reshape(n, h, views, width // views, c).transpose(1, 2)
    return data


def _load_one(root: Path, repo_id: str) -> DemoTensors:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if not (root / "meta" / "info.json").exists():
        raise UsageError(f"no demonstration dataset at {root} (record one with 'benchmark demos')")
    try:
        ds = LeRobotDataset(repo_id, root=root)
        table = ds.hf_dataset.with_format("arrow")[:]
        index = table.column("index").to_numpy()
        if len(index) != ds.meta.total_frames or (len(index) and (np.diff(index) != 1).any()):
            raise ValueError(f"{len(index)} frames, {ds.meta.total_frames} in its metadata")
        rgb, goal = (
            _decode(table.column(k).combine_chunks().field("bytes").to_pylist())
            for k in ("observation.image", "observation.goal")
        )
    except Exception as err:  # noqa: BLE001 - lerobot raises many types for a bad dataset
        raise UsageError(
            f"demonstration dataset {root} is unreadable ({reason(err)}); delete "
            "it and the next run records it again"
        ) from None
    ep = torch.from_numpy(table.column("episode_index").to_numpy().astype(np.int64))
    change = torch.ones(len(ep), dtype=torch.bool)
    change[1:] = ep[1:] != ep[:-1]
    starts = change.nonzero().squeeze(1)
    lengths = torch.diff(torch.cat([starts, torch.tensor([len(ep)])]))

    def labels(key):
        return torch.from_numpy(table.column(key).to_numpy().astype(np.int64))

    return DemoTensors(rgb, goal, labels("action"), labels("executed_action"), starts, lengths)


def _decode(blobs: list[bytes]) -> torch.Tensor:
    """PNG bytes -> (N, H, W, 3) uint8 RGB (OpenCV releases the GIL: two threads)."""
    import cv2

    def one(blob):
        image = cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError("a frame is not a decodable PNG")
        return image[..., ::-1]

    if not blobs:
        return torch.zeros((0, 1, 1, 3), dtype=torch.uint8)
    with ThreadPoolExecutor(2) as pool:
        return torch.from_numpy(np.stack(list(pool.map(one, blobs, chunksize=256))))
