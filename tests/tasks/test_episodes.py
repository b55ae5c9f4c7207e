"""Episode samplers and files: bins, rejection rule, prefix property, bad input."""

from __future__ import annotations

import gzip
import math

import pytest

from benchmark.core.errors import UnknownNameError, UsageError
from tasks import episodes as E
from tasks.geometry import OccupancyGrid
from tasks.houses import generate_house


@pytest.fixture(scope="module")
def scene0():
    return E.scene_episodes("houses", "val", 0, 20)


def test_bins_fields_and_navigability(scene0):
    grid = OccupancyGrid.build(generate_house("houses", "val", 0))
    assert len(scene0) == 60
    for ep in scene0:
        lo, hi = E.DIFFICULTIES[ep["info"]["difficulty"]]
        geo = ep["info"]["geodesic_distance"]
        assert lo <= geo <= hi
        start, goal = ep["start_position"], ep["goals"][0]["position"]
        assert grid.is_navigable((start[0], start[2])) and grid.is_navigable((goal[0], goal[2]))
        assert geo >= ep["info"]["euclidean_distance"] - 1e-3
        assert ep["scene_id"] == "houses/val/000" and ep["goals"][0]["radius"] == 1.0
        assert abs(math.hypot(*ep["start_rotation"]) - 1) < 1e-9


def test_sampler_a_rejects_most_straight_episodes(scene0):
    ratios = [e["info"]["geodesic_distance"] / e["info"]["euclidean_distance"] for e in scene0]
    assert sum(r < E.RATIO_THRESHOLD for r in ratios) <= len(ratios) // 2


def test_sampler_b_balances_straight_and_curved():
    eps = E.scene_episodes("houses", "val-b", 1, 10)
    kinds = [e["info"]["path_type"] for e in eps]
    assert kinds.count("straight") == kinds.count("curved") == 15
    assert eps[0]["start_position"] != E.scene_episodes("houses", "val", 1, 10)[0]["start_position"]


def test_smaller_sets_are_prefixes_and_generation_is_deterministic(scene0):
    small = E.scene_episodes("houses", "val", 0, 7)
    by = {d: [e for e in scene0 if e["info"]["difficulty"] == d][:7] for d in E.DIFFICULTIES}
    assert small == [e for d in E.DIFFICULTIES for e in by[d]]


def test_files_roundtrip_and_eval_round_robin(tmp_path):
    eps = E.eval_episodes("houses", "val", 3, root=str(tmp_path), progress=False)
    assert [e["scene_id"][-3:] for e in eps[:3]] == ["000", "001", "002"]
    assert len(eps) == 9
    assert E.eval_episodes("houses", "val", 3, root=str(tmp_path), progress=False) == eps


def test_corrupt_file_is_a_clear_error(tmp_path):
    path = E.episode_path("houses", "val", 0, str(tmp_path))
    E.write_episodes(path, [{"episode_id": "x"}], 1)
    with pytest.raises(UsageError, match="corrupt episode file"):
        E.read_episodes(path)
    with gzip.open(path, "wb") as f:
        f.write(b"not json")
    with pytest.raises(UsageError, match="corrupt episode file"):
        E.load_scene("houses", "val", 0, 1, root=str(tmp_path), progress=False)


def test_unknown_split_lists_valid_ones():
    with pytest.raises(UnknownNameError, match="val-b"):
        E.resolve_split("houses", "test")
    with pytest.raises(UnknownNameError, match="dataset"):
        E.resolve_split("gibson", "val")
