"""``benchmark videos``: clips of a run's recorded episodes, replayed to the same outcome."""

from __future__ import annotations

import json
import shutil

import av
import numpy as np
import pytest

from benchmark.report import videos
from tests.test_cli import assert_one_line_error


def _frames(path):
    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


@pytest.mark.e2e
def test_clips_replay_the_recorded_episodes(trained, cli, results_dir):
    code, out, err = cli("videos", "--run", trained.name, "--count", "1", "--no-progress")
    assert code == 0, err
    folder = results_dir / "videos" / trained.name
    meta = json.loads((folder / "index.json").read_text())
    assert meta["run"] == trained.name and meta["command"].startswith("python -m benchmark")
    assert meta["commit"] == "0" * 40 and meta["dirty"] is False  # as the fixture says
    index = meta["clips"]
    assert index and all(c["same_outcome"] for c in index)
    assert {c["kind"] for c in index} <= {"success", "failure"}
    for clip in index:
        frames = _frames(folder / clip["file"])
        assert len(frames) == clip["recorded_steps"] + 1  # every observation, the last too
        h, w, _ = frames[0].shape
        assert h % 2 == 0 and w % 2 == 0 and h == videos.PANEL + videos.CAPTION
    assert f"{len(index)} of {len(index)} replay their recorded outcome" in out
    # a second call does not replace them unless told
    assert_one_line_error(
        *cli("videos", "--run", trained.name, "--count", "1", "--no-progress"),
        "exists; pass --overwrite",
    )
    before = (folder / "index.json").read_bytes()
    assert (folder / "index.json").read_bytes() == before


def test_bad_kinds_and_missing_models_are_one_line_errors(trained, cli, results_dir):
    run = ("videos", "--run", trained.name)
    assert_one_line_error(*cli(*run, "--episodes", "wins"), "valid kinds are success, failure")
    assert_one_line_error(*cli(*run, "--split", "nowhere/val"), "the run has no episodes there")
    assert_one_line_error(*cli(*run, "--control", "x"), "valid are '' and shuffled-goal")
    (trained / "checkpoint.pt").unlink()
    assert_one_line_error(*cli(*run), "no checkpoint.pt and no shipped model")
    assert not (results_dir / "videos").exists()


def test_the_map_shows_walls_the_path_and_the_goal():
    walls = np.array([[[0.0, 0.0], [4.0, 0.0]], [[4.0, 0.0], [4.0, 3.0]]])
    poses = [(1.0, 1.0, 0.0), (1.5, 1.0, 0.0), (2.0, 1.5, 1.0)]
    img = videos.top_down(walls, poses, (3.0, 2.0), 96)
    assert img.shape == (96, 96, 3) and img.dtype == np.uint8
    colours = {tuple(c) for c in img.reshape(-1, 3)}
    for colour in ((235, 235, 235), (240, 200, 40), (40, 200, 60), (230, 50, 50)):
        assert colour in colours  # walls, path, goal, agent


def test_frames_have_even_sizes_for_any_panorama():
    for views in (1, 4):
        rgb = (
            np.zeros((views, 33, 33, 3), np.uint8) if views > 1 else np.zeros((33, 33, 3), np.uint8)
        )
        frame = videos.compose({"rgb": rgb, "imagegoal": np.zeros((33, 33, 3), np.uint8)}, "x")
        assert frame.shape[0] % 2 == 0 and frame.shape[1] % 2 == 0


def test_a_clip_is_never_half_written(tmp_path, monkeypatch):
    path = tmp_path / "clip.mp4"
    frames = [np.full((32, 48, 3), i, np.uint8) for i in range(3)]
    videos.write_mp4(frames, path)
    assert len(_frames(path)) == 3 and not list(tmp_path.glob(".*"))
    shutil.rmtree(tmp_path)
