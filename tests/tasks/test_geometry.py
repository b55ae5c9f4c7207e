"""Occupancy grids and geodesic fields on hand-made layouts (distances computed by hand)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tasks.geometry import AGENT_RADIUS, OccupancyGrid, wall_segments
from tasks.house_specs import DoorSpec, HouseSpec, ObjectSpec, RoomSpec
from tasks.houses import generate_house


def _room(x0, x1, z0, z1):
    return RoomSpec(x0, x1, z0, z1, "w", "f", "c")


def _house(rooms, doors=(), objects=()):
    return HouseSpec("test", "t", 0, 2.5, tuple(rooms), tuple(doors), tuple(objects))


def test_single_room_distance_is_euclidean_within_grid_error():
    grid = OccupancyGrid.build(_house([_room(0, 4, 0, 3)]))
    field = grid.field((0.5, 0.5))
    for p in [(3.5, 0.5), (0.5, 2.5), (3.5, 2.5), (2.0, 1.7)]:
        true = math.dist(p, (0.5, 0.5))
        assert true <= grid.distance(field, p) + 1e-6 <= true * 1.03 + 0.05


def test_walls_are_dilated_by_the_agent_radius():
    grid = OccupancyGrid.build(_house([_room(0, 2, 0, 2)]))
    assert not grid.is_navigable((AGENT_RADIUS - 0.03, 1.0))
    assert grid.is_navigable((AGENT_RADIUS + 0.03, 1.0))


def test_path_through_a_doorway_goes_around_the_wall():
    # Two 3x3 rooms side by side, wall at x=3 with a door at z in [2.0, 3.0] (the far end).
    door = DoorSpec(0, 1, "x", 3.0, 2.0, 3.0 - 1e-9, 2.1)
    house = _house([_room(0, 3, 0, 3), _room(3, 6, 0, 3)], [door])
    grid = OccupancyGrid.build(house)
    field = grid.field((1.0, 0.5))
    # Shortest path: (1, .5) -> door corner (3 - r, 2 + r) -> (3 + r, 2 + r) -> (5, .5).
    r = AGENT_RADIUS
    by_hand = math.dist((1, 0.5), (3 - r, 2 + r)) + 2 * r + math.dist((3 + r, 2 + r), (5, 0.5))
    got = grid.distance(field, (5.0, 0.5))
    assert by_hand - 0.05 <= got <= by_hand * 1.03 + 0.05
    assert got > 4.0 + 0.5  # far longer than the straight line (4 m) through the wall


def test_closed_wall_disconnects_rooms():
    house = _house([_room(0, 3, 0, 3), _room(3, 6, 0, 3)])
    grid = OccupancyGrid.build(house)
    # Both rooms are free space, but only one (the largest component) is navigable.
    assert grid.free[grid.cell_of((1.5, 1.5))] and grid.free[grid.cell_of((4.5, 1.5))]
    assert grid.is_navigable((1.5, 1.5)) != grid.is_navigable((4.5, 1.5))


def test_object_blocks_with_its_radius_plus_the_agents():
    obj = ObjectSpec("box", "red", 2.0, 1.5, 0.0, (0.5, 0.5, 0.5), 0.35, 0)
    grid = OccupancyGrid.build(_house([_room(0, 4, 0, 3)], objects=[obj]))
    assert not grid.is_navigable((2.0 + 0.35 + AGENT_RADIUS - 0.03, 1.5))
    assert grid.is_navigable((2.0 + 0.35 + AGENT_RADIUS + 0.03, 1.5))


def test_wall_segments_leave_doorways_open():
    door = DoorSpec(0, 1, "x", 3.0, 1.0, 2.0, 2.1)
    segs = wall_segments(_house([_room(0, 3, 0, 3), _room(3, 6, 0, 3)], [door]))
    on_line = [s for s in segs if np.allclose(s[:, 0], 3.0)]
    covered = sorted(tuple(sorted(s[:, 1])) for s in on_line)
    assert covered == [(0.0, 1.0), (0.0, 1.0), (2.0, 3.0), (2.0, 3.0)]


def test_generated_houses_are_connected():
    # (its speed: tests/perf/test_bench_envs.py::test_bench_occupancy_grid_and_field)
    house = generate_house("houses", "val", 4)
    grid = OccupancyGrid.build(house)
    field = grid.field(tuple(grid.navigable_points()[0]))
    assert grid.navigable.sum() >= 0.95 * grid.free.sum()
    assert np.isfinite(field[grid.navigable]).all()  # every navigable cell is reachable


def test_unreachable_goal_is_rejected():
    grid = OccupancyGrid.build(_house([_room(0, 2, 0, 2)]))
    with pytest.raises(ValueError, match="not navigable"):
        grid.field((0.05, 0.05))
