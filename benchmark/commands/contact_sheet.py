"""``benchmark contact-sheet``: a PNG of sample scenes, observations and goal images.

One row per dataset split: a top view of a scene, then for a few episodes the start
observation beside its goal image (and for ``imagenav-perturbed`` the perturbed goal),
so a person can see what the agents see. Written to ``results/figures/``.
"""

from __future__ import annotations

import argparse

from benchmark.core.argtypes import at_least, new_file, resolution

NAME = "contact-sheet"
HELP = "write a PNG of sample observations and goal images per dataset (results/figures/)"
SPLITS = (("houses", "train"), ("houses", "val"), ("houses-large", "val"), ("houses-novel", "val"))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=new_file, default=None,
                        help="PNG file (default: results/figures/contact_sheet.png)")  # fmt: skip
    parser.add_argument("--episodes", type=at_least(1), default=3, help="episodes per dataset row")
    parser.add_argument("--resolution", type=resolution, default=128)


def contact_sheet(out: str, episodes: int = 3, resolution: int = 128) -> str:
    """Render the sheet to ``out`` and return the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from tqdm import tqdm

    from tasks import episodes as E
    from tasks.imagenav import ImageNavEnv, ImageNavPerturbedEnv

    cols = 1 + 3 * episodes
    fig, axes = plt.subplots(len(SPLITS), cols, figsize=(1.6 * cols, 1.8 * len(SPLITS)))
    for row, (name, split) in enumerate(tqdm(SPLITS, desc="contact sheet", unit="row")):
        eps = (E.train_episodes(name, 3 * episodes, progress=False) if split == "train"
               else E.eval_episodes(name, split, episodes, progress=False))  # fmt: skip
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
                (pobs["imagegoal"], f"perturbed goal\nh{cam['height']:.2f} p{cam['pitch']:+.0f} "
                                    f"f{cam['hfov']:.0f}"),
            )  # fmt: skip
            for j, (img, title) in enumerate(panels):
                ax = axes[row, 1 + 3 * k + j]
                ax.imshow(img)
                ax.set_title(title, fontsize=6)
        axes[row, 0].imshow(top)
        axes[row, 0].set_title(f"{name}/{split}\n{info['scene_id']}", fontsize=6)
        env.close()
        pert.close()
    from benchmark.curves import save_image_grid

    return save_image_grid(fig, axes, out)


def main(args: argparse.Namespace) -> int:
    from benchmark.core.runs import results_root

    out = args.out or results_root() / "figures" / "contact_sheet.png"
    path = contact_sheet(str(out), args.episodes, args.resolution)
    print(f"wrote {path}")
    return 0
