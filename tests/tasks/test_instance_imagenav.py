"""Instance ImageNav: goal instances, distractors, view points, coverage, the env.

Episodes are 2 per difficulty of houses/val scene 0-1 (generation renders the coverage
checks, ~3 s per scene); one env at 32x32 is shared by the env tests.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tasks  # noqa: F401 - registers the gymnasium ids
from baselines.reference import BlindAgent, OracleAgent
from benchmark.core.errors import UnknownNameError
from tasks import episodes as E
from tasks import instance_episodes as IE
from tasks.geometry import OccupancyGrid, wall_segments
from tasks.houses import generate_house
from tasks.imagenav import ImageNavEnv
from tasks.instance_imagenav import InstanceImageNavEnv

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out

RES = 32


@pytest.fixture(scope="module")
def scene0():
    return IE.scene_episodes("houses", "val", 0, 2)


@pytest.fixture(scope="module")
def episodes():
    return E.eval_episodes("houses", "val", 3, progress=False, kind="instance")


def test_episode_fields_follow_habitat_instance_imagenav(scene0):
    assert len(scene0) == 6 and {e["info"]["difficulty"] for e in scene0} == set(E.DIFFICULTIES)
    for ep in scene0:
        for key in ("goal_object_id", "goal_image_id", "object_category", *E.REQUIRED_KEYS):
            assert key in ep
        goal = ep["goals"][0]
        assert ep["goal_object_id"] == f"{ep['scene_id']}_{goal['object_id']}"
        assert goal["object_category"] == ep["object_category"]
        assert 0 <= ep["goal_image_id"] < len(goal["image_goals"]) <= IE.IMAGES_PER_INSTANCE
        for ig in goal["image_goals"]:
            assert 0.8 <= ig["position"][1] <= 1.5 and -5 <= ig["pitch"] <= 5
            assert 60 <= ig["hfov"] <= 120 and ig["frame_coverage"] >= IE.MIN_FRAME_COVERAGE
        lo, hi = E.DIFFICULTIES[ep["info"]["difficulty"]]
        assert lo <= ep["info"]["geodesic_distance"] <= hi


def test_generation_is_deterministic_and_a_prefix(scene0):
    assert IE.scene_episodes("houses", "val", 0, 2) == scene0
    # Across groups too: scene 10's medium/hard episodes once depended on how many easy
    # groups had been drawn before them (a field cut at the easy bin's range, reused).
    few = IE.scene_episodes("houses", "val", 10, 10)
    more = IE.scene_episodes("houses", "val", 10, 20)
    assert [e for e in more if int(e["episode_id"][-5:]) < 10] == few


def test_scenes_without_a_goal_instance_are_left_out():
    """houses-novel/val/009 has no category that recurs in another room."""
    assert IE.scene_episodes("houses-novel", "val", 9, 2) == []
    scenes = IE.goal_scenes("houses-novel", "val")
    assert 9 not in scenes and len(scenes) == 13


def test_distractors_share_the_category_in_other_rooms(scene0):
    house = generate_house("houses", "val", 0)
    for ep in scene0:
        goal = ep["goals"][0]
        obj = house.objects[goal["object_id"]]
        assert IE.category(obj) == goal["object_category"] and goal["distractors"]
        for j in goal["distractors"]:
            other = house.objects[j]
            assert IE.category(other) == goal["object_category"] and other.room != obj.room


def test_view_points_are_free_near_and_see_the_instance(scene0):
    house = generate_house("houses", "val", 0)
    grid = OccupancyGrid.build(house)
    segs = wall_segments(house)
    for ep in scene0:
        goal = ep["goals"][0]
        obj = house.objects[goal["object_id"]]
        pts = np.asarray([vp["agent_state"]["position"][::2] for vp in goal["view_points"]])
        assert len(pts) >= IE.MIN_VIEW_POINTS
        assert all(grid.is_navigable(p) for p in pts)
        assert (np.hypot(pts[:, 0] - obj.x, pts[:, 1] - obj.z) - obj.radius).max() <= (
            IE.VIEW_RADIUS + 1e-6
        )
        assert IE.line_of_sight(pts, (obj.x, obj.z), segs).all()


def test_goal_images_show_their_instance_when_rendered(scene0):
    """Re-render each stored goal camera: the instance covers its recorded share."""
    house = generate_house("houses", "val", 0)
    world = IE._world()
    world.load(house, tuple(scene0[0]["start_position"][::2]), 0.0)
    seen = {}
    for ep in scene0:
        goal = ep["goals"][0]
        for ig in goal["image_goals"]:
            cam = dict(
                pos=(ig["position"][0], ig["position"][2]),
                direction=E.quaternion_yaw(ig["rotation"]),
                height=ig["position"][1],
                pitch=ig["pitch"],
                hfov=ig["hfov"],
            )
            ((_img, mask),) = world.instance_views(goal["object_id"], [cam])
            seen[(goal["object_id"], ig["frame_coverage"])] = float(mask.mean())
    for (_, stored), measured in seen.items():
        assert measured >= IE.MIN_FRAME_COVERAGE and measured == pytest.approx(stored, abs=1e-3)


def test_line_of_sight_is_blocked_by_a_wall():
    segs = np.array([[[1.0, -1.0], [1.0, 1.0]]])
    pts = np.array([[0.0, 0.0], [0.0, 2.0], [1.5, 0.0]])
    assert IE.line_of_sight(pts, (2.0, 0.0), segs).tolist() == [False, True, True]


def test_multi_source_field_is_the_minimum_of_single_fields():
    house = generate_house("houses", "val", 1)
    grid = OccupancyGrid.build(house)
    rows, cols = np.nonzero(grid.navigable)
    cells = np.stack([rows[[10, 4000]], cols[[10, 4000]]], 1)
    both = grid.field_to_cells(cells)
    singles = [grid.field(grid.center(int(i), int(j))) for i, j in cells]
    assert np.allclose(both, np.minimum(*singles), atol=1e-4)
    with pytest.raises(ValueError):
        grid.field_to_cells(np.empty((0, 2)))


@pytest.fixture(scope="module")
def env(episodes):
    e = InstanceImageNavEnv("houses", "val", resolution=RES, episodes=episodes)
    yield e
    e.close()


def test_check_env_and_the_imagenav_spaces(episodes):
    e = gymnasium.make(
        "fgbench/InstanceImageNav-v0",
        resolution=RES,
        episodes=episodes[:2],
        disable_env_checker=True,
    )
    check_env(e.unwrapped, skip_render_check=True)
    nav = ImageNavEnv("houses", "val", RES)
    assert e.unwrapped.observation_space == nav.observation_space
    assert e.unwrapped.action_space == nav.action_space
    e.close()


def _run(env, agent, index):
    obs, info = env.reset(seed=index, options={"episode_index": index})
    agent.reset(env, index)
    while True:
        obs, _r, term, trunc, info = env.step(agent.act(obs, info))
        if term or trunc:
            return info


def test_oracle_solves_instance_episodes_and_blind_does_not(env, episodes):
    oracle = [_run(env, OracleAgent(), i) for i in range(len(episodes))]
    assert np.mean([i["success"] for i in oracle]) >= 0.99
    assert min(i["spl"] for i in oracle) > 0.5
    for info in oracle:
        assert info["distance_to_goal"] < 1.0 and info["goal_object_id"]
    blind = [_run(env, BlindAgent(), i) for i in range(len(episodes))]
    assert np.mean([i["success"] for i in blind]) < 0.5


def test_success_is_near_a_view_point_and_facing_is_measured(env):
    env.reset(options={"episode_index": 0})
    x, z, _ = env.agent_pose()
    gx, gz, yaw = env.goal_pose()
    assert yaw == pytest.approx(math.atan2(-(gz - z), gx - x))
    cells = env.view_point_cells()
    first = env._grid.center(*cells[0])
    assert env.geodesic_distance(first) < 0.05


def test_reset_is_deterministic(env):
    a = env.reset(seed=3)[0]
    b = env.reset(seed=3)[0]
    assert np.array_equal(a["imagegoal"], b["imagegoal"]) and np.array_equal(a["rgb"], b["rgb"])


@pytest.mark.parametrize(
    ("dataset", "split", "needle"),
    [
        ("rooms", "val", "multi-room"),
        ("houses", "val-b", "split-B"),
        ("houses", "test", "unknown split"),
        ("castles", "val", "unknown dataset"),
    ],
)
def test_bad_names_are_one_line_errors(dataset, split, needle):
    with pytest.raises(UnknownNameError) as err:
        InstanceImageNavEnv(dataset, split, resolution=RES)
    assert needle in str(err.value) and "\n" not in str(err.value)
