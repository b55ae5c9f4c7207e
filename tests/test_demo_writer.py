"""The in-memory LeRobotDataset writer against lerobot's own add_frame/save_episode path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from baselines.trainers import demos
from baselines.trainers.demo_writer import DemoWriter, image_stats


def _episodes(seed=0, lengths=(5, 1, 9, 3, 7)):
    """Distinct frames (each one's index is painted into it) so reordering shows."""
    gen = np.random.default_rng(seed)
    out, k = [], 0
    for n in lengths:
        frames = []
        for _ in range(n):
            rgb = gen.integers(0, 256, (16, 24, 3), dtype=np.uint8)
            goal = np.full((16, 16, 3), k % 256, dtype=np.uint8)
            rgb[0, 0] = k % 256
            frames.append(({"rgb": rgb, "imagegoal": goal}, int(gen.integers(4)), k % 4))
            k += 1
        out.append(frames)
    return out


def _lerobot_reference(root, episodes):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset.create(
        repo_id="ref",
        fps=demos.FPS,
        root=root,
        use_videos=False,
        features=demos.features((16, 24, 3), (16, 16, 3)),
    )
    for frames in episodes:
        for obs, label, executed in frames:
            ds.add_frame(
                {
                    "observation.image": obs["rgb"],
                    "observation.goal": obs["imagegoal"],
                    "action": np.array([label]),
                    "executed_action": np.array([executed]),
                    "task": "t",
                }
            )
        ds.save_episode()
    ds.finalize()


def _write(root, episodes, **kw):
    writer = DemoWriter(root, "fast", (16, 24, 3), (16, 16, 3), **kw)
    for frames in episodes:
        for obs, label, executed in frames:
            writer.add(obs, label, executed, "t")
        writer.end_episode()
    writer.finalize()
    return writer


@pytest.mark.parametrize("flush_frames", [pytest.param(1, marks=pytest.mark.e2e), 4, 10_000])
def test_fast_writer_matches_lerobot_writer(tmp_path, flush_frames):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    episodes = _episodes()
    _lerobot_reference(tmp_path / "ref", episodes)
    writer = _write(tmp_path / "fast", episodes, flush_frames=flush_frames)
    assert (writer.episodes, writer.frames) == (5, 25)
    ref, fast = (
        LeRobotDataset("ref", root=tmp_path / "ref"),
        LeRobotDataset("fast", root=tmp_path / "fast"),
    )
    assert (len(fast), fast.meta.total_episodes) == (len(ref), ref.meta.total_episodes) == (25, 5)
    for i in range(len(ref)):
        a, b = ref[i], fast[i]
        for key in (
            "observation.image",
            "observation.goal",
            "action",
            "executed_action",
            "timestamp",
            "frame_index",
            "episode_index",
            "index",
            "task_index",
        ):
            assert torch.equal(a[key], b[key]), (i, key)
    for col in ("length", "dataset_from_index", "dataset_to_index", "data/file_index"):
        assert list(ref.meta.episodes[col]) == list(fast.meta.episodes[col]), col
    for key in ("action", "frame_index", "index"):
        for stat in ("min", "max", "mean", "std", "count"):
            np.testing.assert_allclose(ref.meta.stats[key][stat], fast.meta.stats[key][stat])
    for stat in ("min", "max", "mean"):
        np.testing.assert_allclose(
            ref.meta.stats["observation.image"][stat],
            fast.meta.stats["observation.image"][stat],
            atol=1e-6,
        )
    # lerobot 0.4.4 computes image std on uint8 samples and gets ~0 (overflow); ours is
    # the pixel std of the frames
    pixels = np.stack([o["rgb"] for frames in episodes for o, _, _ in frames]) / 255.0
    np.testing.assert_allclose(
        fast.meta.stats["observation.image"]["std"].ravel(), pixels.reshape(-1, 3).std(0), rtol=1e-6
    )
    # our own reader sees the same episodes in the same order
    mine = demos.load(tmp_path / "fast", "fast")
    assert mine.lengths.tolist() == [5, 1, 9, 3, 7]
    assert mine.goal[:, 0, 0, 0].tolist() == list(range(25))


def test_fast_writer_rotates_parquet_files(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "fast"
    writer = DemoWriter(root, "fast", (16, 24, 3), (16, 16, 3), flush_frames=3)
    writer.meta.info["data_files_size_in_mb"] = 0.002  # ~2 KB: a new file every episode or so
    for frames in _episodes(lengths=(4, 4, 4, 4)):
        for obs, label, executed in frames:
            writer.add(obs, label, executed, "t")
        writer.end_episode()
    writer.finalize()
    files = sorted((root / "data").rglob("*.parquet"))
    assert len(files) > 1
    ds = LeRobotDataset("fast", root=root)
    assert [int(ds[i]["index"]) for i in range(len(ds))] == list(range(16))
    assert [int(ds[i]["observation.goal"][0, 0, 0] * 255 + 0.5) for i in range(16)] == list(
        range(16)
    )


def test_image_stats_layout_and_quantiles():
    frames = np.zeros((2, 4, 4, 3), dtype=np.uint8)
    frames[1] = 255
    s = image_stats(frames)
    assert s["mean"].shape == (3, 1, 1) and s["count"].tolist() == [2]
    assert np.allclose(s["mean"], 0.5) and np.allclose(s["q01"], 0) and np.allclose(s["q99"], 1)


def test_fast_writer_refuses_bad_use(tmp_path):
    writer = DemoWriter(tmp_path / "w", "w", (16, 24, 3), (16, 16, 3))
    with pytest.raises(ValueError, match="without frames"):
        writer.end_episode()
    obs, label, executed = _episodes(lengths=(1,))[0][0]
    writer.add(obs, label, executed, "a")
    with pytest.raises(ValueError, match="one task per episode"):
        writer.add(obs, label, executed, "b")
    with pytest.raises(ValueError, match="unfinished episode"):
        writer.finalize()
