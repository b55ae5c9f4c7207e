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
        description="CPU-scale reproduction on 2 cores (hours): 64x64, short budgets",
        overrides=MappingProxyType(
            {
                # Documented deviation (REFERENCE.md 8): 64x64 trains ~12x faster on CPU.
                "env.resolution": 64,
                "env.max_episode_steps": 200,
                "env.eval_max_episode_steps": 200,
                "env.train_episodes_per_scene": 500,
                "ppo.num_envs": 2,
                "train.total_steps": 1_000_000,
                "train.checkpoint_interval": 100_000,
                "eval.episodes_per_difficulty": 50,
                "eval.workers": 2,
            }
        ),
        task_overrides=MappingProxyType(
            {
                # Decision-level tabletop task: objects are 3-4 px wide at 64x64, so keep
                # 128x128; episodes are 5-12 decisions, so short chunks and a few hundred
                # demos are many epochs' worth of data at ~0.2 s a decision.
                "rearrange": MappingProxyType(
                    {
                        "env.resolution": 128,
                        "il.demos": 300,
                        "il.epochs": 6,
                        "il.bptt": 8,
                        "il.batch_episodes": 16,
                        "il.dagger_iterations": 2,
                        "il.dagger_episodes": 50,
                        "il.dagger_beta0": 0.5,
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
