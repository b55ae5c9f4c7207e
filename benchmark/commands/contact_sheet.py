"""``benchmark contact-sheet``: a PNG of sample scenes, observations and goal images.

One row per dataset split: a top view of a scene, then for a few episodes the start
observation beside its goal image (and for ``imagenav-perturbed`` the perturbed goal),
so a person can see what the agents see; ``houses-pybullet/val`` shows the same episodes as
``houses/val`` drawn by the other renderer. A last row shows instance ImageNav episodes:
the start, the goal image with the goal instance outlined, and a same-category distractor
(outlined) seen from one of its view points. Written to ``results/figures/``.
"""

from __future__ import annotations

import argparse

from benchmark.core.argtypes import at_least, new_file, resolution

NAME = "contact-sheet"
HELP = "write a PNG of sample observations and goal images per dataset (results/figures/)"
SPLITS = (
    ("houses", "train"),
    ("houses", "val"),
    ("houses-pybullet", "val"),
    ("houses-large", "val"),
    ("houses-novel", "val"),
)
OUTLINE = (255, 230, 0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=new_file,
        default=None,
        help="PNG file (default: results/figures/contact_sheet.png)",
    )
    parser.add_argument("--episodes", type=at_least(1), default=3, help="episodes per dataset row")
    parser.add_argument("--resolution", type=resolution, default=128)


def contact_sheet(out: str, episodes: int = 3, resolution: int = 128) -> str:
    """Render the sheet to ``out`` and return the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from tqdm import tqdm

    from tasks import episodes as E
    from tasks.imagenav import ImageNavEnv
    from tasks.imagenav_variants import ImageNavPerturbedEnv

    cols = 1 + 3 * episodes
    rows = len(SPLITS) + 1
    fig, axes = plt.subplots(rows, cols, figsize=(1.6 * cols, 1.8 * rows))
    for row, (name, split) in enumerate(tqdm(SPLITS, desc="contact sheet", unit="row")):
        eps = (
            E.train_episodes(name, 3 * episodes, progress=False)
            if split == "train"
            else E.eval_episodes(name, split, episodes, progress=False)
        )
        picks = [eps[i * len(eps) // episodes] for i in range(episodes)]
        env = ImageNavEnv(name, split, resolution, episodes=picks)
        pert = ImageNavPerturbedEnv(name, split, resolution, episodes=picks)
        top = None
        for k in range(episodes):
            obs, info = env.reset(seed=k, options={"episode_index": k})
            if top is None:
                top = env._world.render_top_view(render_agent=True)
            pobs, pinfo = pert.reset(seed=k, options={"episode_index": k})
            cam = pinfo["goal_camera"]
            panels = (
                (obs["rgb"], f"start {info['difficulty']}\n{info['distance_to_goal']:.1f} m"),
                (obs["imagegoal"], "goal"),
                (
                    pobs["imagegoal"],
                    f"perturbed goal\nh{cam['height']:.2f} p{cam['pitch']:+.0f} f{cam['hfov']:.0f}",
                ),
            )
            for j, (img, title) in enumerate(panels):
                ax = axes[row, 1 + 3 * k + j]
                ax.imshow(img)
                ax.set_title(title, fontsize=6)
        axes[row, 0].imshow(top)
        axes[row, 0].set_title(f"{name}/{split}\n{info['scene_id']}", fontsize=6)
        env.close()
        pert.close()
    _instance_row(axes[-1], episodes, resolution)
    from benchmark.report.curves import save_image_grid

    return save_image_grid(fig, axes, out)


def outlined(img, mask):
    """``img`` with the boundary of ``mask`` painted in :data:`OUTLINE`."""
    from scipy import ndimage

    edge = mask & ~ndimage.binary_erosion(mask, iterations=max(1, img.shape[0] // 64))
    out = img.copy()
    out[edge] = OUTLINE
    return out


def _instance_row(axes, episodes: int, resolution: int) -> None:
    """Instance ImageNav on houses/val: start, outlined goal instance, outlined distractor."""
    from tasks import episodes as E
    from tasks import instance_episodes as IE
    from tasks.instance_imagenav import InstanceImageNavEnv

    eps = E.eval_episodes("houses", "val", episodes, progress=False, kind="instance")
    picks = [eps[i * len(eps) // episodes] for i in range(episodes)]
    env = InstanceImageNavEnv("houses", "val", resolution=resolution, episodes=picks)
    for k in range(episodes):
        obs, info = env.reset(seed=k, options={"episode_index": k})
        world, house = env._world, env._scene(env.episode["scene_id"])[0]
        gx, gz, gyaw = env._goal_view(env.episode)
        cam = {"pos": (gx, gz), "direction": gyaw, **env.goal_camera(env.episode)}
        ((goal, mask),) = world.instance_views(env.instance_index(), [cam])
        other = env.episode["goals"][0]["distractors"][0]
        obj = house.objects[other]
        i, j = IE.view_point_cells(house, env._grid, obj)[0]
        vx, vz = env._grid.center(int(i), int(j))
        ((seen, dmask),) = world.instance_views(
            other, [{"pos": (vx, vz), "direction": IE.heading_to((vx, vz), (obj.x, obj.z))}]
        )
        panels = (
            (obs["rgb"], f"start {info['difficulty']}\n{info['distance_to_goal']:.1f} m"),
            (outlined(goal, mask), f"goal: {info['object_category']}\ncover {mask.mean():.2f}"),
            (outlined(seen, dmask), "a distractor\n(same category)"),
        )
        for c, (img, title) in enumerate(panels):
            axes[1 + 3 * k + c].imshow(img)
            axes[1 + 3 * k + c].set_title(title, fontsize=6)
        if k == 0:
            axes[0].imshow(world.render_top_view(render_agent=True))
            axes[0].set_title(f"instance-imagenav\n{info['scene_id']}", fontsize=6)
    env.close()


def main(args: argparse.Namespace) -> int:
    from benchmark.core.runs import results_root

    out = args.out or results_root() / "figures" / "contact_sheet.png"
    path = contact_sheet(str(out), args.episodes, args.resolution)
    print(f"wrote {path}")
    return 0
