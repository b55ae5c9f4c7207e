"""The pybullet renderer of houses: same geometry and dynamics as MiniWorld, other pixels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tasks import episodes as E
from tasks.geometry import wall_segments
from tasks.houses import dataset, generate_house
from tasks.imagenav import FORWARD, LEFT, ImageNavEnv

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out

RES = 48


@pytest.fixture(scope="module")
def worlds():
    from tasks.pybullet_world import PybulletHouseWorld

    pb = PybulletHouseWorld(RES)
    yield pb, pb._mw
    pb.close()


def _poses(n=6):
    eps = E.eval_episodes("houses", "val", 2, progress=False)
    return [
        (e["scene_id"], e["start_position"][::2], E.quaternion_yaw(e["start_rotation"]))
        for e in eps[:n]
    ]


def _wall_depth(house, pos, yaw, hfov, width):
    """Depth along the view axis of the wall that each column's horizontal ray meets
    (the walls are MiniWorld's collision segments, ``wall_segments``); NaN where the ray
    first passes an object taller than 1 m (the horizon rows may see its top)."""
    segs = wall_segments(house)
    tall = [(o.x, o.z, o.radius) for o in house.objects if o.size[1] > 1.0]
    out = []
    for c in range(width):
        off = math.atan((1 - 2 * (c + 0.5) / width) * math.tan(math.radians(hfov) / 2))
        dx, dz = math.cos(yaw + off), -math.sin(yaw + off)
        best = math.inf
        for (ax, az), (bx, bz) in segs:
            ex, ez = bx - ax, bz - az
            den = dx * ez - dz * ex
            if abs(den) < 1e-12:
                continue
            t = ((ax - pos[0]) * ez - (az - pos[1]) * ex) / den
            u = ((ax - pos[0]) * dz - (az - pos[1]) * dx) / den
            if t > 0 and 0 <= u <= 1:
                best = min(best, t)
        for cx, cz, r in tall:  # the ray's closest approach to the object's centre
            along = (cx - pos[0]) * dx + (cz - pos[1]) * dz
            miss = abs((cx - pos[0]) * dz - (cz - pos[1]) * dx)
            if 0 < along < best + r and miss < r + 0.05:
                best = math.nan
        out.append(best * math.cos(off))
    return np.asarray(out)


@pytest.mark.parametrize("hfov", [90.0, 60.0, 120.0])
def test_pybullet_depth_matches_the_walls_of_the_spec(worlds, hfov):
    """The horizon row's depth is the distance to MiniWorld's walls: same geometry, camera
    position and intrinsics. Tolerance: 6% + 5 cm (pictures stand 5 cm off the wall;
    TinyRenderer is up to ~9 cm off at 120 deg) and one pixel's shift."""
    pb, _ = worlds
    seen_all = []
    for sid, pos, yaw in _poses(4):
        house = generate_house("houses", "val", int(sid.split("/")[2]))
        pb.load(house, pos, yaw)
        depth = pb.render_depth_view(hfov=hfov)
        horizon = depth[RES // 2 - 1 : RES // 2 + 1].mean(0)
        expect = _wall_depth(house, pos, yaw, hfov, RES)
        # Within one pixel's shift (rasterisers differ in their pixel-centre rule).
        near = np.stack([expect, np.roll(expect, 1), np.roll(expect, -1)])
        lo, hi = near.min(0) * 0.94 - 0.05, near.max(0) * 1.06 + 0.05
        seen = np.isfinite(near).all(0)
        close = (horizon >= lo) & (horizon <= hi)
        assert close[seen].mean() >= 0.9, (sid, hfov, np.round(horizon - expect, 2))
        seen_all.append(seen)
    assert np.concatenate(seen_all).mean() > 0.5  # most columns were compared


def test_same_pose_looks_alike_in_both_renderers(worlds):
    """Coarse grey images of one pose are closer across renderers than two poses are."""
    pb, mw = worlds
    poses = _poses(4)
    grey = {}
    for k, (sid, pos, yaw) in enumerate(poses):
        pb.load(generate_house("houses", "val", int(sid.split("/")[2])), pos, yaw)
        mw.set_pose(pos, yaw)
        for name, img in (("pb", pb.render_view()), ("mw", mw.render_view())):
            g = img.astype(float).mean(-1).reshape(8, RES // 8, 8, RES // 8).mean((1, 3))
            grey[name, k] = (g - g.mean()) / (g.std() + 1e-6)
        assert not np.array_equal(pb.render_view(), mw.render_view())  # other pixels
    for k in range(len(poses)):
        same = np.abs(grey["pb", k] - grey["mw", k]).mean()
        others = [j for j in range(len(poses)) if j != k]
        other = min(np.abs(grey["pb", k] - grey["mw", j]).mean() for j in others)
        assert same < other, (k, same, other)


def test_camera_height_and_pitch_change_the_view(worlds):
    """The floor at the image's bottom row is at depth ~ height / tan(HFOV / 2)."""
    pb, _ = worlds
    sid, pos, yaw = _poses(1)[0]
    pb.load(generate_house("houses", "val", int(sid.split("/")[2])), pos, yaw)
    low, high = (np.median(pb.render_depth_view(height=h)[-1]) for h in (0.8, 1.5))
    assert low == pytest.approx(0.8, rel=0.15) and high == pytest.approx(1.5, rel=0.15)
    up, down = (pb.render_depth_view(pitch=p) for p in (5.0, -5.0))
    assert not np.allclose(up, down)


def test_houses_pybullet_is_the_houses_val_split_with_other_pixels():
    spec = dataset("houses-pybullet")
    assert spec.renderer == "pybullet" and spec.scenes_of == "houses"
    a = E.eval_episodes("houses-pybullet", "val", 2, progress=False)
    assert a == E.eval_episodes("houses", "val", 2, progress=False)
    envs = [ImageNavEnv(ds, "val", RES, episodes=a[:2]) for ds in ("houses", "houses-pybullet")]
    infos = []
    for env in envs:
        env.reset(options={"episode_index": 1})
        trace = [env.step(act)[4] for act in (FORWARD, FORWARD, LEFT, FORWARD, FORWARD)]
        infos.append([(round(i["distance_to_goal"], 6), i["collided"], i["pose"]) for i in trace])
        env.close()
    assert infos[0] == infos[1]  # dynamics and measures are MiniWorld's in both


def test_meshes_keep_miniworld_textures(worlds):
    """A mesh whose material MiniWorld textures (its .mtl, or meshes/<name>.png for the
    default material) is textured in pybullet too."""
    import os

    from tasks.houses import miniworld_dir
    from tasks.pybullet_world import _mesh_chunks

    for name in ("cone", "office_chair", "medkit", "barrel", "office_desk", "potion"):
        textures = [chunk[4] for chunk in _mesh_chunks(name)[1]]
        if os.path.exists(os.path.join(miniworld_dir(), "meshes", f"{name}.png")):
            assert any(textures), name
