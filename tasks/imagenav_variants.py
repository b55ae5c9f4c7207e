"""The ImageNav variants that differ from ``tasks/imagenav.py``'s env in one respect:
panoramic cameras (``imagenav-pano`` / ``fgbench/ImageNavPano-v0``) and perturbed goal
cameras (``imagenav-perturbed`` / ``fgbench/ImageNavPerturbed-v0``); registered in
``tasks/__init__.py``."""

from __future__ import annotations

import math

import numpy as np

from benchmark.core.seeding import rng
from tasks.imagenav import ImageNavEnv


class ImageNavPanoEnv(ImageNavEnv):
    """Panoramic ImageNav: four RGB cameras, the goal image is the front view.

    **Task Description:** as :class:`ImageNavEnv`, but ``rgb`` is (4, H, W, 3): the
    front, left, right and back cameras of the agent (paper "4 RGB setting"; Mem-Aug,
    OVRL); ``imagegoal`` is the goal's front view only (paper supp.).

    **Randomizations:** as :class:`ImageNavEnv`.

    **Success Conditions:** as :class:`ImageNavEnv`.
    """

    num_views = 4
    _OFFSETS = (0.0, math.pi / 2, -math.pi / 2, math.pi)  # front, left, right, back

    def _views(self) -> np.ndarray:
        yaw = float(self._world.agent.dir)
        return np.stack([self._world.render_view(None, yaw + o) for o in self._OFFSETS])


class ImageNavPerturbedEnv(ImageNavEnv):
    """ImageNav whose goal images come from perturbed cameras (paper, robustness study).

    **Task Description:** as :class:`ImageNavEnv`; only the goal camera differs from the
    agent's camera (agents are trained on ``imagenav`` and evaluated here).

    **Randomizations:** per episode, seeded by its id (``benchmark.core.seeding``): goal camera
    height ~ U(0.8, 1.5) m, pitch ~ U(-5, 5) deg, HFOV ~ U(60, 120) deg (FGPrompt
    ``sensors.yaml``: height 1.25 -0.45/+0.25, pitch +-5, HFOV 60-120; rendered directly at
    that HFOV instead of FGPrompt's 120-deg render and centre crop, the same pinhole image).
    ``info["goal_camera"]`` holds the values.

    **Success Conditions:** as :class:`ImageNavEnv`.
    """

    def goal_camera(self, episode: dict) -> dict[str, float]:
        g = rng("goal-camera", episode["scene_id"], episode["episode_id"])
        return {
            "height": float(g.uniform(0.8, 1.5)),
            "pitch": float(g.uniform(-5.0, 5.0)),
            "hfov": float(g.uniform(60.0, 120.0)),
        }
