"""ImageNav without goal background (paper supp. Table 6): only objects and pictures stay."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.core.errors import UsageError
from tasks import episodes as E
from tasks.imagenav import ImageNavEnv
from tasks.imagenav_nobg import ImageNavNoBackgroundEnv

RES = 48


def test_background_is_zeroed_and_objects_are_kept():
    eps = E.eval_episodes("rooms", "val", 3, progress=False)
    full, nobg = (
        cls("rooms", "val", RES, episodes=eps) for cls in (ImageNavEnv, ImageNavNoBackgroundEnv)
    )
    kept = []
    for i in range(len(eps)):
        a, _ = full.reset(options={"episode_index": i})
        b, _ = nobg.reset(options={"episode_index": i})
        assert np.array_equal(a["rgb"], b["rgb"])  # the agent's own view is not masked
        shown = b["imagegoal"].any(-1)
        assert np.array_equal(b["imagegoal"][shown], a["imagegoal"][shown])
        kept.append(shown.mean())
        house = full._scene(full.episode["scene_id"])[0]
        gx, gz, gyaw = full._goal_view(full.episode)
        cam = {"pos": (gx, gz), "direction": gyaw, **full.goal_camera(full.episode)}
        ((_, mask),) = full._world.masked_views([], [cam])
        assert not mask.any() and house.objects  # hiding nothing changes nothing
    assert 0 < np.mean(kept) < 0.9  # some of every goal is background, some is not
    full.close()
    nobg.close()


def test_another_renderer_is_refused():
    with pytest.raises(UsageError, match="another renderer"):
        ImageNavNoBackgroundEnv("houses-pybullet", "val", RES)
