"""The imitation-gap diagnostic (benchmark/diagnostics/imitation_gap.py): visibility geometry,
the frame summary's shares and flips, success split by episode group, and one real sample
of oracle frames."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmark.diagnostics import imitation_gap as gap


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-3, 3),
    st.floats(-3, 3),
    st.floats(-math.pi, math.pi),
    st.floats(0.2, 3.0),
    st.floats(-math.pi, math.pi),
)
def test_visibility_follows_the_bearing_and_the_walls(x, z, yaw, dist, off):
    """A goal at bearing ``yaw + off``: in view exactly when |off| <= 45 deg; a wall across
    the line between agent and goal hides it, a wall behind the goal does not."""
    bearing = yaw + off
    goal = (x + dist * math.cos(bearing), z - dist * math.sin(bearing))
    far = np.array([[[x + 50.0, z + 50.0], [x + 51.0, z + 51.0]]])  # a wall out of the way
    in_fov, clear = gap.goal_visibility(far, (x, z, yaw), goal)
    wrapped = abs(math.atan2(math.sin(off), math.cos(off)))
    if abs(wrapped - math.pi / 4) > 1e-6:
        assert in_fov == (wrapped <= math.pi / 4)
    assert clear
    # a wall segment through the midpoint, across the line of sight
    mid = np.array([(x + goal[0]) / 2, (z + goal[1]) / 2])
    normal = np.array([math.sin(bearing), math.cos(bearing)])  # perpendicular to (cos, -sin)
    across = np.array([[mid - normal, mid + normal]])
    assert gap.goal_visibility(across, (x, z, yaw), goal)[1] is False
    beyond = across + 2 * np.array([math.cos(bearing), -math.sin(bearing)]) * dist
    assert gap.goal_visibility(beyond, (x, z, yaw), goal)[1] is True


def test_frame_summary_shares_labels_and_flipped_turns():
    frames = pd.DataFrame(
        {
            "visible": [True, True, False, False, False, False],
            "shape": ["straight"] * 2 + ["detour"] * 4,
            "label": ["FORWARD", "LEFT", "LEFT", "RIGHT", "RIGHT", "STOP"],
            "predicted": ["FORWARD", "LEFT", "RIGHT", "LEFT", "RIGHT", "STOP"],
        }
    )
    summary = gap.frame_summary(frames).set_index(["goal_in_view", "shape"])
    assert summary["share"].sum() == pytest.approx(1.0)
    hidden = summary.loc[(False, "detour")]
    assert hidden["frames"] == 4 and hidden["label_right"] == pytest.approx(0.5)
    assert hidden["accuracy"] == pytest.approx(0.5)
    assert hidden["turn_flipped"] == pytest.approx(2 / 3)  # 2 of its 3 turns the other way
    assert summary.loc[(True, "straight"), "turn_flipped"] == 0.0


def test_sr_by_group_splits_each_agents_seeds(tmp_path):
    geometry = pd.DataFrame(
        {
            "scene_id": ["rooms/val/000"] * 4,
            "episode_id": ["0", "1", "2", "3"],
            "shape": ["straight", "straight", "detour", "detour"],
            "goal_in_view": [True, False, False, False],
        }
    )
    runs = []
    for seed, wins in enumerate(([1, 1, 0, 0], [1, 0, 0, 0])):
        path = tmp_path / f"r{seed}"
        path.mkdir()
        pd.DataFrame(
            {
                "dataset": "rooms",
                "split": "val",
                "control": ["", "", "", "", "shuffled-goal"],
                "scene_id": "rooms/val/000",
                "episode_id": ["0", "1", "2", "3", "0"],
                "success": [*map(float, wins), 1.0],
            }
        ).to_parquet(path / "episodes.parquet")
        runs.append(path)
    sr = gap.sr_by_group({"EF": runs}, geometry, "rooms/val").set_index("group")
    assert sr.loc["shape=straight", "sr"] == pytest.approx(75.0)  # (100 + 50) / 2
    assert sr.loc["shape=detour", "sr"] == 0.0  # the control's success does not count
    assert sr.loc["shape=straight", "episodes"] == 2 and sr.loc["shape=straight", "seeds"] == 2
    assert sr.loc["shape=straight", "lo"] <= 75.0 <= sr.loc["shape=straight", "hi"]


@pytest.mark.e2e
def test_oracle_frames_of_the_mini_recipe_are_labelled_and_located():
    frames = gap.sample_frames(3)
    assert set(frames.columns) >= {"label", "executed", "in_fov", "line_of_sight", "shape"}
    assert frames["episode"].nunique() == 3 and set(frames["label"]) <= set(gap.ACTIONS)
    assert (frames["visible"] == (frames["in_fov"] & frames["line_of_sight"])).all()
    # same seed, same frames
    again = gap.sample_frames(3)
    pd.testing.assert_frame_equal(frames, again)


def test_bad_model_and_profile_are_one_line_errors(cli, results_dir, tmp_path):
    code, _, err = cli("imitation-gap", "--model", str(tmp_path))
    assert code == 2 and "not a model folder" in err and len(err.strip().splitlines()) == 1
    code, _, err = cli("imitation-gap", "--profile", "nope")
    assert code == 2 and "no recorded imagenav runs of profile 'nope'" in err
