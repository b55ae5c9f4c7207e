"""Procedural houses: determinism, dataset parameters, style banks, object placement."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.core.errors import UnknownNameError
from tasks.houses import DATASETS, bank, generate_house, num_scenes


def test_same_index_same_house_and_different_indices_differ():
    assert generate_house("houses", "train", 5) == generate_house("houses", "train", 5)
    assert generate_house("houses", "train", 5) != generate_house("houses", "train", 6)
    assert generate_house("houses", "val", 0) != generate_house("houses", "train", 0)


@pytest.mark.parametrize(
    ("name", "lo", "hi"), [("houses", 3, 8), ("houses-novel", 3, 8), ("rooms", 1, 2)]
)
def test_room_counts(name, lo, hi):
    split = "train" if name in ("houses", "rooms") else "val"
    counts = [len(generate_house(name, split, i).rooms) for i in range(6)]
    assert all(lo <= c <= hi for c in counts)


def test_large_houses_have_more_and_larger_rooms():
    h = generate_house("houses-large", "val", 1)
    assert 8 <= len(h.rooms) <= 15
    area = np.mean([(r.max_x - r.min_x) * (r.max_z - r.min_z) for r in h.rooms])
    small = generate_house("houses", "val", 1)
    assert area > np.mean([(r.max_x - r.min_x) * (r.max_z - r.min_z) for r in small.rooms])


def test_split_sizes():
    assert num_scenes("houses", "train") == 72 and num_scenes("houses", "val") == 14
    assert num_scenes("rooms", "train") == 72 and num_scenes("rooms", "val") == 14
    assert set(DATASETS) == {"rooms", "houses", "houses-large", "houses-novel", "houses-pybullet"}


def test_the_pybullet_split_shows_the_houses_scenes():
    assert generate_house("houses-pybullet", "val", 3) == generate_house("houses", "val", 3)
    assert num_scenes("houses-pybullet", "val") == 14
    with pytest.raises(UnknownNameError):
        num_scenes("houses-pybullet", "train")  # only the val scenes are rendered


def test_novel_banks_are_disjoint_from_base():
    base, novel = bank("base"), bank("novel")
    for attr in ("walls", "floors", "ceilings", "box_textures", "pictures", "box_colors"):
        assert not set(getattr(base, attr)) & set(getattr(novel, attr)), attr
    assert not set(base.meshes) & set(novel.meshes)
    used = generate_house("houses-novel", "val", 2)
    textures = {t for r in used.rooms for t in (r.wall_tex, r.floor_tex, r.ceil_tex)}
    assert textures <= set(novel.walls + novel.floors + novel.ceilings)


def test_objects_do_not_overlap_and_keep_doorways_free():
    h = generate_house("houses", "train", 3)
    assert h.objects
    for i, a in enumerate(h.objects):
        for b in h.objects[i + 1 :]:
            assert np.hypot(a.x - b.x, a.z - b.z) >= a.radius + b.radius
        for d in h.doors:
            cx, cz = d.center
            assert np.hypot(a.x - cx, a.z - cz) > a.radius + 0.5


def test_object_types_repeat_across_rooms():
    h = generate_house("houses", "train", 0)
    kinds = [(o.kind, o.name) for o in h.objects]
    assert len(set(kinds)) < len(kinds)


@pytest.mark.parametrize(
    ("args", "word"),
    [
        (("nope", "val", 0), "dataset"),
        (("houses", "test", 0), "split"),
        (("houses", "val", 99), "scene index"),
    ],
)
def test_bad_names_raise_clear_errors(args, word):
    with pytest.raises(UnknownNameError, match=word):
        generate_house(*args)
