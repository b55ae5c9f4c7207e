"""Which renderer a navigation dataset is drawn with: MiniWorld (``tasks/world.py``) or
pybullet's TinyRenderer (``tasks/pybullet_world.py``, the cross-renderer split)."""

from __future__ import annotations

from tasks.houses import dataset
from tasks.pybullet_world import PybulletHouseWorld
from tasks.world import make_world


def make_renderer(dataset_name: str, resolution: int):
    """The world a navigation env of ``dataset_name`` renders with: MiniWorld's
    :class:`HouseWorld`, or pybullet's (``tasks/pybullet_world.py``) for a dataset whose
    ``renderer`` is ``pybullet``."""
    if dataset(dataset_name).renderer == "pybullet":
        return PybulletHouseWorld(resolution)
    return make_world(resolution)
