"""The three run profiles: smoke (CI), mini (CPU-scale reproduction), paper.

A profile is a set of ``--set``-style overrides on top of the paper defaults in
``benchmark/config.py``; ``paper`` overrides nothing. Register new profiles here.
"""

from __future__ import annotations

from types import MappingProxyType

from benchmark.registry import PROFILES, ProfileSpec

PROFILES.register(
    ProfileSpec(
        name="paper",
        description="the paper's protocol: PPO, 500M steps (ablations 50M), 128x128, 500-step eval",
    )
)

PROFILES.register(
    ProfileSpec(
        name="mini",
        description=(
            "CPU-scale reproduction on 2 cores (~2 h per table): DAgger instead of PPO, "
            "64x64, a curriculum of easy (1.5-3 m) training goals, short budgets"
        ),
        overrides=MappingProxyType(
            {
                # Documented deviation (REFERENCE.md 8): 64x64 trains ~12x faster on CPU.
                "env.resolution": 64,
                "env.max_episode_steps": 60,
                "env.eval_max_episode_steps": 200,
                "env.train_episodes_per_scene": 500,
                # Curriculum of short goals (REFERENCE.md 8); evaluation keeps all three bins.
                "env.train_difficulties": ("easy",),
                # PPO, if asked for with --trainer ppo: 1M steps (the paper: 500M).
                "ppo.num_envs": 2,
                "train.total_steps": 1_000_000,
                "train.checkpoint_interval": 100_000,
                # DAgger (the default trainer of this profile, see ``trainers`` below).
                # 1,200 oracle episodes = 24k frames (recorded once, shared by every agent),
                # BC 5 epochs, 2 DAgger rounds of 80 episodes with 2-epoch refits: ~220k
                # training samples per agent, ~15-25 min each on 2 cores.
                "il.demos": 1200,
                "il.lr": 1e-3,
                "il.batch_episodes": 8,
                "il.epochs": 5,
                "il.dagger_epochs": 2,
                "il.dagger_iterations": 2,
                "il.dagger_episodes": 80,
                "il.dagger_beta0": 0.5,
                # The fusion table's split only (houses-large/novel feed other tables):
                # an agent at the floor runs every episode to the 200-step cap.
                "eval.splits": ("houses/val",),
                "eval.episodes_per_difficulty": 20,
                "eval.workers": 2,
            }
        ),
        trainers=MappingProxyType(
            {t: "dagger" for t in ("imagenav", "imagenav-pano", "imagenav-perturbed")}
        ),
        task_overrides=MappingProxyType(
            {
                # Decision-level tabletop task: objects are 3-4 px wide at 64x64, so keep
                # 128x128; episodes are 5-12 decisions, so short chunks and a few hundred
                # demos are many epochs' worth of data at ~0.2 s a decision.
                "rearrange": MappingProxyType(
                    {
                        "env.resolution": 128,
                        "env.max_episode_steps": 200,
                        "env.train_difficulties": (),
                        "il.demos": 300,
                        "il.lr": 3e-4,
                        "il.batch_episodes": 16,
                        "il.epochs": 6,
                        "il.dagger_epochs": 0,
                        "il.bptt": 8,
                        "il.dagger_iterations": 2,
                        "il.dagger_episodes": 50,
                        "il.dagger_beta0": 0.5,
                        "eval.splits": (),
                        "eval.episodes_per_difficulty": 20,
                        "eval.workers": 1,
                    }
                )
            }
        ),
    )
)

PROFILES.register(
    ProfileSpec(
        name="smoke",
        description="end-to-end in well under 2 minutes on 2 cores (CI): tiny budgets, 64x64",
        overrides=MappingProxyType(
            {
                "env.resolution": 64,
                "env.max_episode_steps": 40,
                # hard episodes need ~55 oracle steps: a lower cap would fail them
                "env.eval_max_episode_steps": 100,
                "env.train_episodes_per_scene": 30,
                "env.train_scenes": 4,
                "ppo.num_envs": 2,
                "ppo.num_steps": 16,
                "train.total_steps": 64,
                "train.checkpoint_interval": 32,
                "train.log_interval": 1,
                "eval.episodes_per_difficulty": 2,
                "il.demos": 4,
                "il.epochs": 1,
                "il.dagger_iterations": 1,
                "il.dagger_episodes": 2,
            }
        ),
    )
)
