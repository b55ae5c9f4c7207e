"""ImageNav on procedural houses (``imagenav`` / ``fgbench/ImageNav-v0``, registered in
``tasks/__init__.py``; the panoramic and perturbed-camera variants are in
``tasks/imagenav_variants.py``). Reward: ZER's (docs/reference.md §2); measures: habitat's
(docs/reference.md §3, ``tasks/nav_metrics.py``), with distances geodesic on the occupancy
grid (``tasks/geometry.py``).

Example:
    >>> env = ImageNavEnv(dataset="houses", split="val", per_difficulty=1, resolution=32)
    >>> obs, info = env.reset(seed=0, options={"episode_index": 0})  # doctest: +SKIP
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from benchmark.core.config import EvalConfig
from benchmark.core.errors import UnknownNameError, UsageError
from tasks import episodes as E
from tasks.configs import NavEnvConfig
from tasks.contract import Metric
from tasks.geometry import GeodesicCache, OccupancyGrid
from tasks.house_specs import parse_scene_id
from tasks.houses import generate_house
from tasks.nav_actions import FORWARD, FORWARD_STEP, LEFT, RIGHT, STOP, TURN_STEP
from tasks.nav_metrics import SUCCESS_DISTANCE, soft_spl, spl, wrap_angle, zer_potential
from tasks.renderers import make_renderer
from tasks.world import CAMERA_HEIGHT, HFOV

ANGLE_SUCCESS = math.radians(25.0)
"""ZER's view-match angle threshold."""
SLACK = -0.01
AGENT_SNAP = 1.0
"""How far (m) the agent's own position snaps to the geodesic field when it stands in a
free pocket outside the navigable component (``OccupancyGrid.distance``); the oracle's
look-ahead does not snap, so its demonstrations are unchanged."""
SUCCESS_REWARD = 10.0
TRAIN_EPISODES_PER_SCENE = NavEnvConfig.train_episodes_per_scene
"""Paper supp. "Dataset details": 9k episodes per training scene (the run config's default)."""
EVAL_PER_DIFFICULTY = EvalConfig.episodes_per_difficulty
"""Paper: 1k episodes per level per evaluation split (the run config's default)."""


class ImageNavEnv(gymnasium.Env):
    """Image-goal navigation in a procedural house, one forward RGB camera.

    **Task Description:** the agent starts at a random pose in a house and gets an image
    taken at the goal pose (same camera: 1.25 m high, HFOV 90, no pitch). It must reach the
    goal and call STOP. Actions: 0 STOP, 1 FORWARD 0.25 m, 2 TURN LEFT 30 deg, 3 TURN
    RIGHT 30 deg; collisions block the move (no sliding). Observations: ``rgb`` (H, W, 3)
    and ``imagegoal`` (H, W, 3), uint8. The pose and metrics are in ``info`` only.

    **Randomizations:** the episode (scene, start position and yaw, goal position and
    view yaw) from the episode file of ``dataset``/``split``, chosen by ``reset``'s seed
    or ``options["episode_index"]``; scenes are deterministic per (dataset, split, index).

    **Success Conditions:** STOP called with geodesic distance to the goal < 1.0 m
    (``success``); ``angle_success`` additionally needs the heading within 25 deg of the
    goal view. Episodes end on STOP or after ``max_episode_steps`` (truncation).

    Args:
        dataset: ``houses``, ``houses-large`` or ``houses-novel``.
        split: ``train``, ``val`` or ``val-b`` (see ``tasks/episodes.py``).
        resolution: square image side (paper: 128).
        max_episode_steps: step cap (paper: 500 in evaluation, 1000 in training).
        episodes: an explicit list of episode dicts; default: the split's episodes.
        per_difficulty: evaluation splits: episodes per difficulty (paper: 1000).
        episodes_per_scene: train split: episodes per scene (paper: 9000).
        train_scenes: train split: use the first N training scenes (default 72: all of
            ``houses``; a dataset with fewer uses all of its own).
        train_difficulties: train split: only these difficulty bins (default: all).
        scene_repeat_episodes: random resets draw this many episodes in a row from one
            scene (default 1: every episode independent).
        render_mode: ``rgb_array`` (the current ``rgb`` view) or None.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012
    num_views = 1
    EPISODE_KIND = "imagenav"
    """Which episode files the env reads (``tasks/episodes.py``)."""

    def __init__(
        self,
        dataset: str = "houses",
        split: str = "val",
        resolution: int = NavEnvConfig.resolution,
        max_episode_steps: int = NavEnvConfig.eval_max_episode_steps,
        episodes: Sequence[dict] | None = None,
        per_difficulty: int | None = None,
        episodes_per_scene: int = NavEnvConfig.train_episodes_per_scene,
        train_scenes: int = NavEnvConfig.train_scenes,
        train_difficulties: Sequence[str] = (),
        scene_repeat_episodes: int = 1,
        goal_min_wall: float = 0.0,
        render_mode: str | None = None,
    ):
        E.resolve_split(dataset, split)  # unknown dataset or split -> UnknownNameError
        if render_mode not in (None, "rgb_array"):
            raise UsageError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.dataset, self.split, self.resolution = dataset, split, int(resolution)
        self.max_episode_steps, self.render_mode = int(max_episode_steps), render_mode
        self._episodes = list(episodes) if episodes is not None else None
        self._per_difficulty = per_difficulty or EVAL_PER_DIFFICULTY
        self._per_scene = int(episodes_per_scene)
        self._train_scenes = train_scenes
        self._train_difficulties = tuple(train_difficulties)
        self._goal_min_wall = float(goal_min_wall)
        if self._goal_min_wall > 0 and type(self).goal_camera is not ImageNavEnv.goal_camera:
            raise UsageError(
                "env.train_goal_min_wall filters goal images taken with the "
                f"agent's camera; {type(self).__name__}'s differs"
            )
        self._scene_repeat = max(1, int(scene_repeat_episodes))
        self._scene_left, self._scene_pool = 0, []
        self._by_scene: dict[str, list[int]] | None = None
        for d in self._train_difficulties:
            if d not in E.DIFFICULTIES:
                raise UnknownNameError(
                    "bin", d, list(E.DIFFICULTIES), where="in train_difficulties"
                )
        r = self.resolution
        view = (r, r, 3) if self.num_views == 1 else (self.num_views, r, r, 3)
        self.observation_space = spaces.Dict(
            {
                "rgb": spaces.Box(0, 255, view, np.uint8),
                "imagegoal": spaces.Box(0, 255, (r, r, 3), np.uint8),
            }
        )
        self.action_space = spaces.Discrete(4)
        self._world = None
        self._scenes: OrderedDict[str, tuple[Any, OccupancyGrid]] = OrderedDict()
        self._fields = GeodesicCache()
        self.episode: dict | None = None

    # --- the task contract (tasks/contract.py) ---------------------------------------
    METRICS = (
        Metric("success", "rate", summary=True),
        Metric("spl", "rate", summary=True),
        Metric("soft_spl", "rate", summary=True),
        Metric("distance_to_goal"),
        Metric("angle_to_goal"),
        Metric("angle_success", "rate"),
        Metric("num_steps", "count"),
        Metric("collisions", "count"),
        Metric("return"),
        Metric("geodesic_distance", source="plan"),
        Metric("path_length"),
    )

    @classmethod
    def config_kwargs(
        cls, cfg: Any, *, dataset: str, split: str, training: bool, plan: list | None = None
    ) -> dict:
        """Constructor arguments for a run config (``benchmark/core/config.py``); ``plan`` (from
        :meth:`eval_plan`) becomes the env's episode list."""
        kwargs = {"dataset": dataset, "split": split, "resolution": cfg.env.resolution}
        if training:
            kwargs.update(
                max_episode_steps=cfg.env.max_episode_steps,
                episodes_per_scene=cfg.env.train_episodes_per_scene,
                train_scenes=cfg.env.train_scenes,
                train_difficulties=cfg.env.train_difficulties,
                scene_repeat_episodes=cfg.env.train_scene_repeat_episodes,
                goal_min_wall=cfg.env.train_goal_min_wall,
            )
        else:
            kwargs.update(max_episode_steps=cfg.env.eval_max_episode_steps)
        if plan is not None:
            kwargs["episodes"] = [{k: v for k, v in e.items() if k != "reset"} for e in plan]
        return kwargs

    @classmethod
    def eval_plan(
        cls, dataset: str, split: str, per_level: int, difficulties: Sequence[str] = ()
    ) -> list[dict]:
        """The split's evaluation episodes, ``per_level`` per difficulty (generated if
        missing), only the bins in ``difficulties`` if given; an episode is reset by its
        index in this list."""
        for d in difficulties:
            if d not in E.DIFFICULTIES:
                raise UnknownNameError("bin", d, list(E.DIFFICULTIES), where="in eval.difficulties")
        episodes = E.eval_episodes(
            dataset, split, per_level, difficulties, progress=True, kind=cls.EPISODE_KIND
        )
        return [{**ep, "reset": {"episode_index": i}} for i, ep in enumerate(episodes)]

    @classmethod
    def prepare(cls, *, workers: int = 1, **kwargs: Any) -> None:
        """Generate the episode files an env with ``kwargs`` will read, once, in this
        process (with a progress bar), before vectorised workers start and would race."""
        if kwargs.get("split", "val") == "train" and kwargs.get("episodes") is None:
            per_scene = kwargs.get("episodes_per_scene") or TRAIN_EPISODES_PER_SCENE
            E.train_episodes(
                kwargs.get("dataset", "houses"),
                per_scene,
                kwargs.get("train_scenes"),
                workers=workers,
                kind=cls.EPISODE_KIND,
            )

    # --- episodes and scenes --------------------------------------------------------
    @property
    def episodes(self) -> list[dict]:
        """The episode list (loaded, and generated if missing, on first use)."""
        if self._episodes is None:
            if self.split == "train":
                self._episodes = E.train_episodes(
                    self.dataset,
                    self._per_scene,
                    self._train_scenes,
                    progress=False,
                    difficulties=self._train_difficulties,
                    min_goal_wall=self._goal_min_wall,
                    kind=self.EPISODE_KIND,
                )
            else:
                self._episodes = E.eval_episodes(
                    self.dataset, self.split, self._per_difficulty, kind=self.EPISODE_KIND
                )
        return self._episodes

    def _scene(self, sid: str):
        if sid not in self._scenes:
            house = generate_house(*parse_scene_id(sid))
            self._scenes[sid] = (house, OccupancyGrid.build(house))
            if len(self._scenes) > 4:
                self._scenes.popitem(last=False)
        self._scenes.move_to_end(sid)
        return self._scenes[sid]

    def goal_camera(self, episode: dict) -> dict[str, float]:
        """Camera of the goal image: height (m), pitch (deg), hfov (deg)."""
        del episode
        return {"height": CAMERA_HEIGHT, "pitch": 0.0, "hfov": HFOV}

    def _goal_field(self, episode: dict) -> np.ndarray:
        """The geodesic field the episode's distances are measured in (to the goal point)."""
        goal = episode["goals"][0]["position"]
        return self._fields.field(episode["scene_id"], self._grid, (goal[0], goal[2]))

    def _render_goal(self, episode: dict) -> np.ndarray:
        """The goal image: the goal camera's view (after the world is loaded)."""
        gx, gz, gyaw = self._goal_view(episode)
        return self._world.render_view((gx, gz), gyaw, **self.goal_camera(episode))

    def _goal_view(self, episode: dict) -> tuple[float, float, float]:
        """(x, z, yaw) of the goal image's camera (ImageNav: the goal pose)."""
        del episode
        return self.goal_pose()

    # --- privileged state (reference agents, tests) -----------------------------------
    def agent_pose(self) -> tuple[float, float, float]:
        """(x, z, yaw) of the agent; yaw in (-pi, pi], MiniWorld's heading convention."""
        a = self._world.agent
        return float(a.pos[0]), float(a.pos[2]), wrap_angle(float(a.dir))

    def goal_pose(self) -> tuple[float, float, float]:
        """(x, z, yaw) of the goal view."""
        g = self.episode["goals"][0]
        return g["position"][0], g["position"][2], wrap_angle(E.quaternion_yaw(g["rotation"]))

    def geodesic_distance(self, point: Sequence[float], snap: float = 0.0) -> float:
        """Geodesic distance (m) from (x, z) to the goal (inf if unreachable); ``snap``:
        see ``OccupancyGrid.distance`` (the agent's own distance snaps by 1 m)."""
        return self._grid.distance(self._field, point, snap)

    def is_free(self, point: Sequence[float]) -> bool:
        """Whether the agent may stand at (x, z), by MiniWorld's own collision test."""
        return not self._world.collides(point)

    def free_points(self, points: np.ndarray) -> np.ndarray:
        """:meth:`is_free` of each (x, z) row of ``points`` (one vectorised test)."""
        return ~self._world.collides_many(np.asarray(points, dtype=np.float64))

    def dart_action(self, gen: np.random.Generator) -> int:
        """A random non-STOP action, for DART-noised demonstrations (the oracle still
        labels the state; a random STOP would only end the episode)."""
        return int(gen.integers(1, 4))

    def angle_to_goal(self) -> float:
        """Absolute heading difference (rad) between agent and goal view, in [0, pi]."""
        return abs(wrap_angle(self.agent_pose()[2] - self.goal_pose()[2]))

    def _sample_index(self) -> int:
        """A random episode; with ``scene_repeat_episodes`` k > 1, k in a row from one scene
        (habitat's iterator groups episodes by scene too): a scene switch costs ~0.4 s of
        house and grid building, a same-scene reset ~25 ms.

        With k > 1 the env is a stateful episode iterator, as habitat's: the scene is drawn
        at the first reset of each block of k, so a seeded reset depends on the block it
        falls in. A fresh env given the same sequence of seeds replays the same episodes
        (the trainers and demo recording always start from a fresh env); with k = 1 every
        seeded reset is independent of the ones before it."""
        if self._scene_repeat == 1:
            return int(self.np_random.integers(len(self.episodes)))
        if self._by_scene is None:
            self._by_scene = {}
            for i, ep in enumerate(self.episodes):
                self._by_scene.setdefault(ep["scene_id"], []).append(i)
        if self._scene_left <= 0:
            scenes = sorted(self._by_scene)
            self._scene_pool = self._by_scene[scenes[int(self.np_random.integers(len(scenes)))]]
            self._scene_left = self._scene_repeat
        self._scene_left -= 1
        return self._scene_pool[int(self.np_random.integers(len(self._scene_pool)))]

    def restart_episodes(self) -> None:
        """Forget the scene block in progress, as a fresh env has none: the next reset
        draws a new block (PPO's ``train.exact_resume`` segments start so)."""
        self._scene_left, self._scene_pool = 0, []

    def draw_episode_index(self, seed: int) -> int:
        """The episode index that ``reset(seed=seed)`` would draw now, advancing the episode
        iterator as that reset would. A recorder stepping several envs in lockstep draws
        every episode on one env, in order, and resets the env that runs it with
        ``options={"episode_index": ...}``: each episode is the one a single env would have
        run (``baselines/trainers/recorders.py``)."""
        gymnasium.Env.reset(self, seed=seed)  # seeds np_random exactly as reset does
        return self._sample_index()

    # --- gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "episode" in options:
            episode = options["episode"]
        else:
            n = len(self.episodes)
            index = options.get("episode_index")
            index = self._sample_index() if index is None else int(index)
            if not 0 <= index < n:
                raise UsageError(f"episode_index {index} out of range 0..{n - 1}")
            episode = self.episodes[index]
        if self._world is None:
            self._world = make_renderer(self.dataset, self.resolution)
        self.episode = episode
        house, self._grid = self._scene(episode["scene_id"])
        self._field = self._goal_field(episode)
        start = episode["start_position"]
        self._world.load(house, (start[0], start[2]), E.quaternion_yaw(episode["start_rotation"]))
        self._goal_image = self._render_goal(episode)
        self._steps, self._collisions, self._path = 0, 0, 0.0
        self._d_start = self.geodesic_distance((start[0], start[2]))
        self._potential = zer_potential(self._d_start, self.angle_to_goal())
        self._done = False
        return self._obs(), self._info(collided=False)

    def _views(self) -> np.ndarray:
        return self._world.render_view()

    def _obs(self) -> dict[str, np.ndarray]:
        return {"rgb": self._views(), "imagegoal": self._goal_image.copy()}

    def _info(self, collided: bool) -> dict[str, Any]:
        x, z, yaw = self.agent_pose()
        info = {
            "episode_id": self.episode["episode_id"],
            "scene_id": self.episode["scene_id"],
            "difficulty": self.episode["info"]["difficulty"],
            "pose": (x, z, yaw),
            "collided": collided,
            "distance_to_goal": self.geodesic_distance((x, z), snap=AGENT_SNAP),
            "angle_to_goal": self.angle_to_goal(),
            "num_steps": self._steps,
            "goal_camera": self.goal_camera(self.episode),
        }
        return info

    def step(self, action):
        if self.episode is None or self._done:
            raise UsageError("step() called before reset() or after the episode ended")
        try:
            valid = int(action) == action and 0 <= int(action) <= 3
        except (TypeError, ValueError):
            valid = False
        if not valid:
            raise UsageError(
                f"invalid action {action!r}: expected 0 STOP, 1 FORWARD, 2 LEFT, 3 RIGHT"
            )
        action = int(action)
        self._steps += 1
        collided = False
        if action == FORWARD:
            before = self._world.agent.pos.copy()
            collided = not self._world.move_agent(FORWARD_STEP, 0.0)
            self._collisions += int(collided)
            self._path += float(np.linalg.norm(self._world.agent.pos - before))
        elif action in (LEFT, RIGHT):
            self._world.turn_agent(TURN_STEP if action == LEFT else -TURN_STEP)
        info = self._info(collided)
        d, angle = info["distance_to_goal"], info["angle_to_goal"]
        potential = zer_potential(d, angle)
        reward = SLACK
        if math.isfinite(potential):  # off the navigable component d is inf: no shaping
            reward += self._potential - potential  # (the last finite potential carries over)
            self._potential = potential
        terminated = action == STOP
        success = terminated and d < SUCCESS_DISTANCE
        if success:
            reward += SUCCESS_REWARD * (0.5 + 0.5 * (angle <= ANGLE_SUCCESS))
        truncated = not terminated and self._steps >= self.max_episode_steps
        if terminated or truncated:
            self._done = True
            info.update(
                success=float(success),
                spl=spl(success, self._d_start, self._path),
                soft_spl=soft_spl(d, self._d_start, self._path),
                angle_success=float(success and angle <= ANGLE_SUCCESS),
                collisions=self._collisions,
                path_length=self._path,
                geodesic_start=self._d_start,
            )
        return self._obs(), float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode == "rgb_array" and self._world is not None:
            views = self._views()
            return views if views.ndim == 3 else np.concatenate(list(views), axis=1)
        return None

    def close(self):
        if self._world is not None:
            self._world.close()
            self._world = None
