"""ImageNav whose goal images keep only objects and pictures (paper supp. Table 6).

Registered in ``tasks/__init__.py`` as ``imagenav-nobg`` / ``fgbench/ImageNavNoBackground-v0``.
The paper zeroes the background pixels (walls, floors and other "uncountable" stuff) of
the goal image from HM3D v2's semantic annotations and evaluates FGPrompt-MF on it; here
the segmentation comes from the renderer: the goal view rendered with and without every
object and picture of the house (``HouseWorld.foreground_views``), and the pixels that do
not change by more than 12 levels in some channel are set to 0. It is close, not exact: an
object pixel that looks like the wall behind it is lost (about 3% of the object pixels of
houses/val goal views, measured in review). Agents are trained on ``imagenav`` and
evaluated here (``benchmark eval``).
"""

from __future__ import annotations

import numpy as np

from benchmark.core.errors import UsageError
from tasks.houses import dataset as dataset_spec
from tasks.imagenav import ImageNavEnv


class ImageNavNoBackgroundEnv(ImageNavEnv):
    """ImageNav with the goal image's background zeroed.

    **Task Description:** as :class:`tasks.imagenav.ImageNavEnv`; the ``imagegoal`` pixels
    that show walls, floors or ceilings are 0, those that show an object or a picture are
    unchanged. The agent's own view is not masked.

    **Randomizations:** as :class:`tasks.imagenav.ImageNavEnv`.

    **Success Conditions:** as :class:`tasks.imagenav.ImageNavEnv`.
    """

    def __init__(self, dataset: str = "houses", split: str = "val", *args, **kwargs):
        self.check_split(dataset, split)
        super().__init__(dataset, split, *args, **kwargs)

    @staticmethod
    def check_split(dataset: str, split: str) -> None:
        """Raise a one-line error unless MiniWorld draws ``dataset`` (it segments the goal)."""
        del split
        if dataset_spec(dataset).renderer != "miniworld":
            raise UsageError(
                f"imagenav-nobg segments goals with MiniWorld; dataset {dataset!r} "
                "is drawn by another renderer"
            )

    def _render_goal(self, episode: dict) -> np.ndarray:
        gx, gz, gyaw = self._goal_view(episode)
        cam = {"pos": (gx, gz), "direction": gyaw, **self.goal_camera(episode)}
        ((img, mask),) = self._world.foreground_views([cam])
        out = img.copy()
        out[~mask] = 0
        return out
