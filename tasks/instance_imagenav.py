"""Instance ImageNav on procedural houses (paper Table 9; Krantz et al. 2022).

Registered in ``tasks/__init__.py`` as ``instance-imagenav`` /
``fgbench/InstanceImageNav-v0``. Episodes: ``tasks/instance_episodes.py``. The agent's
observation and action spaces are :class:`tasks.imagenav.ImageNavEnv`'s, so an
ImageNav-trained agent is evaluated here unchanged (``benchmark eval --run RUN --task
instance-imagenav``), as the paper evaluates its Gibson-trained agents on IIN.

Example:
    >>> env = InstanceImageNavEnv(dataset="houses", split="val", per_difficulty=1)
    >>> obs, info = env.reset(options={"episode_index": 0})  # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any

import numpy as np

from benchmark.core.errors import UnknownNameError
from tasks import episodes as E
from tasks import instance_episodes as IE
from tasks.imagenav import ImageNavEnv
from tasks.nav_metrics import wrap_angle


class InstanceImageNavEnv(ImageNavEnv):
    """Navigate to the object instance shown in the goal image, then STOP.

    **Task Description:** the agent starts in a house and gets an image of one object
    instance taken by a camera that differs from its own (height 0.8-1.5 m, pitch +-5 deg,
    HFOV 60-120 deg). The house holds other instances of the same category in other rooms
    (distractors). Actions, observations (``rgb``, ``imagegoal``) and the step cap as
    :class:`tasks.imagenav.ImageNavEnv`. ``info["goal_camera"]`` holds the goal camera;
    ``distance_to_goal`` is the geodesic distance to the nearest view point and
    ``angle_to_goal`` the angle between the agent's heading and the bearing to the instance.

    **Randomizations:** the episode (scene, start, goal instance and which of its goal
    images) from the ``instance-episodes`` files of ``dataset``/``split``.

    **Success Conditions:** STOP within 1.0 m (geodesic) of any of the instance's view
    points (habitat's ``distance_to: VIEW_POINTS``); SPL against the geodesic distance from
    the start to the nearest view point; ``angle_success`` also needs the instance within
    25 deg of the heading.

    Args: as :class:`tasks.imagenav.ImageNavEnv`; ``dataset`` is one of
        :data:`tasks.instance_episodes.DATASETS` and ``split`` ``train`` or ``val``.
    """

    EPISODE_KIND = "instance"

    def __init__(self, dataset: str = "houses", split: str = "val", **kwargs: Any):
        self.check_split(dataset, split)
        super().__init__(dataset=dataset, split=split, **kwargs)

    @staticmethod
    def check_split(dataset: str, split: str) -> None:
        """Raise a one-line error unless ``dataset/split`` has instance episodes."""
        IE.check_dataset(dataset)
        if split.endswith("-b"):
            E.resolve_split(dataset, split)  # unknown splits get the generic error first
            raise UnknownNameError(
                "split", split, ("train", "val"), where="for instance ImageNav (no split-B sampler)"
            )

    def _image_goal(self, episode: dict) -> dict:
        return episode["goals"][0]["image_goals"][int(episode["goal_image_id"])]

    def goal_camera(self, episode: dict) -> dict[str, float]:
        ig = self._image_goal(episode)
        return {
            "height": float(ig["position"][1]),
            "pitch": float(ig["pitch"]),
            "hfov": float(ig["hfov"]),
        }

    def _goal_view(self, episode: dict) -> tuple[float, float, float]:
        ig = self._image_goal(episode)
        return ig["position"][0], ig["position"][2], E.quaternion_yaw(ig["rotation"])

    def _goal_field(self, episode: dict) -> np.ndarray:
        key = (episode["scene_id"], episode["goal_object_id"])
        return self._fields.get(key, lambda: self._grid.field_to_cells(self.view_point_cells()))

    def view_point_cells(self) -> np.ndarray:
        """(K, 2) grid cells of the episode's view points."""
        pts = [vp["agent_state"]["position"] for vp in self.episode["goals"][0]["view_points"]]
        return np.asarray([self._grid.cell_of((p[0], p[2])) for p in pts], dtype=np.int64)

    def instance_index(self) -> int:
        """Index of the goal instance in the house's ``objects``."""
        return int(self.episode["goals"][0]["object_id"])

    def goal_pose(self) -> tuple[float, float, float]:
        """(x, z) of the instance's centre and the heading that faces it from the agent
        (the oracle turns to it before STOP; ``angle_to_goal`` measures against it)."""
        gx, _, gz = self.episode["goals"][0]["position"]
        x, z, _ = self.agent_pose()
        return gx, gz, wrap_angle(IE.heading_to((x, z), (gx, gz)))

    def _info(self, collided: bool) -> dict[str, Any]:
        info = super()._info(collided)
        info["goal_object_id"] = self.episode["goal_object_id"]
        info["object_category"] = self.episode["object_category"]
        return info
