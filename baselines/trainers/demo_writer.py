"""A LeRobotDataset v3.0 writer for short, image-heavy episodes, at the simulator's pace.

lerobot 0.4.4's own path (``add_frame`` + ``save_episode``) writes every image as a PNG
file, reads it back into the episode's parquet rows through ``datasets.map``, and samples
the files again for the episode statistics, which cost more than twice what the
simulator and the oracle do (docs/performance.md, "Recording"). This writer produces the
same dataset without the round trip through files:

* images are PNG-encoded in memory (OpenCV, compression level 1) and go straight into
  the parquet rows as ``{"bytes", "path"}`` (what lerobot's ``embed_images`` leaves);
* rows are buffered and written in batches of ``flush_frames`` through one
  ``datasets.Dataset.from_dict`` with lerobot's own ``hf_features`` (so the schema and
  its ``huggingface`` metadata are lerobot's), one parquet file per
  ``data_files_size_in_mb`` like lerobot;
* episode metadata, ``info.json``, the task table and the aggregated ``stats.json`` go
  through lerobot's ``LeRobotDatasetMetadata.save_episode``; numeric statistics are
  lerobot's ``compute_episode_stats``; image statistics are computed on the in-memory
  frames (per channel, normalised to [0, 1], shape (3, 1, 1)) from uint8 histograms; their
  quantiles are exact where lerobot's are estimated, and their std is the pixels' std
  (lerobot 0.4.4 runs its running statistics on uint8 samples and reports an image std
  of ~0: ``tests/test_demo_writer.py`` shows both).

``tests/test_demo_writer.py`` writes the same episodes through both writers and checks
that lerobot loads identical frames, labels, indices and episode boundaries.
"""

from __future__ import annotations

import os
import shutil
import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from benchmark.core.errors import UsageError

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_DISABLE_PROGRESS_BARS", "1")  # one bar per command is ours
# ...and lerobot's own enable_progress_bars() then warns on every load: not the user's to fix.
warnings.filterwarnings("ignore", message="Cannot enable progress bars", category=UserWarning)
FPS = 10  # navigation runs at no fixed rate; lerobot needs one for timestamps
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)  # lerobot's DEFAULT_QUANTILES
IMAGE_KEYS = ("observation.image", "observation.goal")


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


def png(image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(
        ".png", np.ascontiguousarray(image[..., ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, 1]
    )
    if not ok:
        raise RuntimeError(f"PNG encoding failed for an image of shape {image.shape}")
    return buf.tobytes()


def _png_runs(frames: np.ndarray) -> list[bytes]:
    """:func:`png` of each frame, encoding a frame equal to the one before it only once (a
    navigation episode's goal image is the same at every step)."""
    out: list[bytes] = []
    for k, frame in enumerate(frames):
        same = k > 0 and np.array_equal(frame, frames[k - 1])
        out.append(out[-1] if same else png(frame))
    return out


def image_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """Per-channel statistics of (N, H, W, 3) uint8 frames in lerobot's layout, all from
    one 256-bin histogram per channel (exact, and ~10x cheaper than float reductions)."""
    channels = frames.reshape(-1, frames.shape[-1]).T  # (3, N*H*W)
    hist = np.stack([np.bincount(c, minlength=256) for c in channels]).astype(np.float64)
    values = np.arange(256) / 255.0
    p = hist / hist.sum(1, keepdims=True)
    mean = p @ values
    cdf = np.cumsum(p, axis=1)
    seen = hist > 0

    def shaped(v):
        return np.asarray(v, dtype=np.float64).reshape(-1, 1, 1)

    stats = {
        "min": shaped(seen.argmax(1) / 255.0),
        "max": shaped((255 - seen[:, ::-1].argmax(1)) / 255.0),
        "mean": shaped(mean),
        "std": shaped(np.sqrt(np.maximum(p @ values**2 - mean**2, 0.0))),
        "count": np.array([len(frames)]),
    }
    for q in QUANTILES:
        stats[f"q{round(q * 100):02d}"] = shaped((cdf >= q - 1e-12).argmax(1) / 255.0)
    return stats


class DemoWriter:
    """Append episodes to a new LeRobotDataset at ``root`` (refuses to clobber one).

    ``add`` one frame per step, ``end_episode`` after each episode, ``finalize`` once
    (without it the parquet footers are missing and lerobot cannot read the dataset).
    """

    def __init__(
        self,
        root: Path,
        repo_id: str,
        rgb_shape,
        goal_shape,
        *,
        overwrite=False,
        flush_frames: int = 2048,
    ):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        root = Path(root)
        if root.exists():
            if not overwrite:
                raise UsageError(f"demonstration dataset {root} exists; pass overwrite to replace")
            shutil.rmtree(root)
        root.parent.mkdir(parents=True, exist_ok=True)
        self.dataset = LeRobotDataset.create(
            repo_id=repo_id,
            fps=FPS,
            root=root,
            features=features(rgb_shape, goal_shape),
            use_videos=False,
        )
        self.meta = self.dataset.meta
        self.root, self.flush_frames = root, int(flush_frames)
        self.frames = self.episodes = 0
        self._episode: list[tuple[np.ndarray, np.ndarray, int, int]] = []
        self._task: str | None = None
        self._rows: dict[str, list] = {k: [] for k in self.dataset.hf_features}
        self._file, self._file_bytes, self._writer = (0, 0), 0, None

    def add(self, obs: dict[str, np.ndarray], label: int, executed: int, task: str) -> None:
        if self._task is not None and task != self._task:
            raise ValueError(f"one task per episode: got {task!r} after {self._task!r}")
        self._task = task
        rgb = np.array(_flatten_views(np.asarray(obs["rgb"])), dtype=np.uint8)
        goal = np.array(obs["imagegoal"], dtype=np.uint8)
        self._episode.append((rgb, goal, int(label), int(executed)))
        self.frames += 1

    def end_episode(self) -> None:
        from lerobot.datasets.compute_stats import compute_episode_stats

        n, task = len(self._episode), self._task
        if n == 0:
            raise ValueError("end_episode() without frames")
        rgb = np.stack([f[0] for f in self._episode])
        goal = np.stack([f[1] for f in self._episode])
        numeric = {
            "action": np.array([[f[2]] for f in self._episode], dtype=np.int64),
            "executed_action": np.array([[f[3]] for f in self._episode], dtype=np.int64),
            "timestamp": (np.arange(n) / FPS).astype(np.float32),
            "frame_index": np.arange(n, dtype=np.int64),
            "episode_index": np.full(n, self.meta.total_episodes, dtype=np.int64),
            "index": np.arange(self.meta.total_frames, self.meta.total_frames + n, dtype=np.int64),
        }
        self.meta.save_episode_tasks([task])
        numeric["task_index"] = np.full(n, self.meta.get_task_index(task), dtype=np.int64)
        stats = compute_episode_stats(numeric, self.dataset.features)
        stats["observation.image"] = image_stats(rgb)
        stats["observation.goal"] = image_stats(goal)
        encoded = {"observation.image": [png(x) for x in rgb], "observation.goal": _png_runs(goal)}
        size = sum(len(b) for v in encoded.values() for b in v)
        limit = self.meta.data_files_size_in_mb * 2**20
        if self._file_bytes and self._file_bytes + size >= limit:
            self._flush()
            self._close()
            from lerobot.datasets.utils import update_chunk_file_indices

            self._file = update_chunk_file_indices(*self._file, self.meta.chunks_size)
        self._file_bytes += size
        start = int(numeric["index"][0])
        for key, blobs in encoded.items():
            self._rows[key].extend(
                {"bytes": b, "path": f"frame-{i:06d}.png"} for i, b in enumerate(blobs)
            )
        for key, values in numeric.items():
            self._rows[key].extend(values.reshape(n, -1)[:, 0].tolist())
        self.meta.save_episode(
            int(numeric["episode_index"][0]),
            n,
            [task],
            stats,
            {
                "data/chunk_index": self._file[0],
                "data/file_index": self._file[1],
                "dataset_from_index": start,
                "dataset_to_index": start + n,
            },
        )
        self._episode, self._task = [], None
        self.episodes += 1
        if len(self._rows["index"]) >= self.flush_frames:
            self._flush()

    def _flush(self) -> None:
        import datasets
        import pyarrow.parquet as pq

        if not self._rows["index"]:
            return
        table = datasets.Dataset.from_dict(self._rows, features=self.dataset.hf_features)
        table = table.with_format("arrow")[:]
        if self._writer is None:
            path = self.root / self.meta.data_path.format(
                chunk_index=self._file[0], file_index=self._file[1]
            )
            path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(
                path, schema=table.schema, compression="snappy", use_dictionary=True
            )
        self._writer.write_table(table)
        self._rows = {k: [] for k in self._rows}

    def _close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer, self._file_bytes = None, 0

    def abandon(self) -> None:
        """Drop what is buffered without writing it: a recording that failed (a full disk,
        a signal) is deleted whole, and lerobot's metadata writer would otherwise retry
        its buffered write when collected, printing that failure as a traceback."""
        import contextlib

        meta = self.dataset.meta
        if hasattr(meta, "metadata_buffer"):
            meta.metadata_buffer.clear()
        for owner, name in ((self, "_writer"), (meta, "writer")):
            writer = getattr(owner, name, None)
            setattr(owner, name, None)
            if writer is not None:
                with contextlib.suppress(Exception):  # its own flush may fail the same way
                    writer.close()

    def finalize(self) -> None:
        if self._episode:
            raise ValueError(f"finalize() with an unfinished episode ({len(self._episode)} frames)")
        self._flush()
        self._close()
        self.dataset.finalize()
