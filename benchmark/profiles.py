"""The three run profiles: smoke (CI), mini (CPU-scale reproduction), paper.

A profile is a set of ``--set``-style overrides on top of the paper defaults in
``benchmark/core/config.py``; ``paper`` overrides nothing. ``overrides`` reach every task,
``env_overrides`` the tasks of one env section (``NavEnvConfig``: the navigation tasks,
``tasks/configs.py``), ``task_overrides`` one task, ``trainer_overrides`` one trainer's runs;
each key is checked against every task it reaches when the profile is registered. Register
new profiles here.
"""

from __future__ import annotations

from types import MappingProxyType

from benchmark.core.fields import IMITATION_POLICY_TRAINERS
from benchmark.core.registry import PROFILES, ProfileSpec

#: The navigation tasks, which the paper trains with DD-PPO (paper supp. "Training &
#: validation details": 8 x RTX 3090, 20 envs; habitat-baselines' DD-PPO recipe via ZER).
NAVIGATION = (
    "imagenav",
    "imagenav-pano",
    "imagenav-perturbed",
    "imagenav-nobg",
    "instance-imagenav",
)

#: A feedforward policy on the current view: no GRU, no previous action.
_FEEDFORWARD = MappingProxyType({"policy.memory": "none", "policy.prev_action": False})

PROFILES.register(
    ProfileSpec(
        name="paper",
        description=(
            "the paper's protocol: DD-PPO (one rank per GPU; torchrun or sweep --launcher "
            "slurm), 500M steps (ablations 50M), 128x128, 500-step eval"
        ),
        # The suite's control (not the paper's): every learned agent again with another
        # episode's goal image, so the tables' control rows and claims fill under paper too.
        # Exact resume: a cluster job requeued after preemption or its time limit goes on
        # from its last checkpoint bit for bit (episodes in progress are cut every
        # train.checkpoint_interval = 10M steps; docs/reliability.md).
        overrides=MappingProxyType(
            {"eval.controls": ("shuffled-goal",), "train.exact_resume": True}
        ),
        trainers=MappingProxyType({t: "ddppo" for t in NAVIGATION}),
    )
)

PROFILES.register(
    ProfileSpec(
        name="paper-ablation",
        description=(
            "the paper's ablation protocol (Tables 3-7, supp. Tables 2-5): paper, 50M steps; "
            "under --profile paper those tables read these runs"
        ),
        # paper sec. 4.3: "all variants in the ablation study are trained for 50M steps"
        overrides=MappingProxyType(
            {
                "train.total_steps": 50_000_000,
                "eval.controls": ("shuffled-goal",),
                "train.exact_resume": True,
            }
        ),
        trainers=MappingProxyType({t: "ddppo" for t in NAVIGATION}),
    )
)

PROFILES.register(
    ProfileSpec(
        name="mini",
        description=(
            "CPU-scale experiment on 2 cores: DAgger of a feedforward policy from DART "
            "demos on the 1-2-room rung, easy goals, 64x64, shuffled-goal controls"
        ),
        overrides=MappingProxyType(
            {
                # 64x64 (~12x cheaper than 128 px on CPU). docs/mini-protocol.md gives each
                # deviation and its measurement.
                "env.resolution": 64,
                # PPO, if asked for with --trainer ppo: 1M steps (the paper: 500M).
                "ppo.num_envs": 2,
                "train.total_steps": 1_000_000,
                "train.checkpoint_interval": 100_000,
                # DAgger (the default trainer of this profile, see ``trainers`` below) of
                # a feedforward policy (``trainer_overrides`` below) on single frames:
                # 5,000 DART-noised oracle demos (25% random non-STOP actions, the oracle
                # labels every state; recorded once by 2 processes, shared by every
                # agent), BC 3 epochs, then one round of 1,000 sampled-policy episodes
                # (oracle share 0.3) with a 1-epoch refit. Class-weighted loss,
                # +-4 px random shift of view and goal alike.
                "il.demos": 5000,
                "il.demo_noise": 0.25,
                "il.class_weighting": "inv_sqrt",
                "il.shift_px": 4,
                "il.lr": 5e-4,
                "il.batch_episodes": 128,
                "il.bptt": 1,
                "il.epochs": 3,
                "il.dagger_epochs": 1,
                "il.dagger_iterations": 1,
                "il.dagger_episodes": 1000,
                "il.dagger_beta0": 0.3,
                "il.record_workers": 2,
                # 8 envs in lockstep per recorder: one batched policy call per DAgger step.
                "il.record_envs": 8,
                # Evaluation: the rung's held-out scenes and the paper's analog (zero-shot),
                # easy goals, sampled actions (greedy decoding of a memoryless policy
                # loops), and each learned agent again with a shuffled goal image.
                "eval.splits": ("rooms/val", "houses/val"),
                "eval.difficulties": ("easy",),
                "eval.episodes_per_difficulty": 100,
                "eval.deterministic": False,
                "eval.controls": ("shuffled-goal",),
                "eval.workers": 2,
            }
        ),
        env_overrides=MappingProxyType(
            {
                # Navigation: the small-world rung (`rooms`, 1-2 rooms) with a curriculum of
                # easy (1.5-3 m) goals.
                "NavEnvConfig": MappingProxyType(
                    {
                        "env.train_dataset": "rooms",
                        "env.train_difficulties": ("easy",),
                        "env.max_episode_steps": 40,
                        "env.eval_max_episode_steps": 100,
                        "env.train_episodes_per_scene": 150,
                    }
                )
            }
        ),
        trainers=MappingProxyType({t: "dagger" for t in NAVIGATION}),
        # The imitation trainers' policy is feedforward (no GRU, no previous action), and
        # so is a fine-tune of one; PPO from scratch keeps the paper's GRU.
        trainer_overrides=MappingProxyType({t: _FEEDFORWARD for t in IMITATION_POLICY_TRAINERS}),
        task_overrides=MappingProxyType(
            {
                # Instance ImageNav needs multi-room houses (a same-category distractor in
                # another room; tasks/instance_episodes.py): no `rooms` rung.
                "instance-imagenav": MappingProxyType(
                    {"env.train_dataset": "houses", "eval.splits": ("houses/val",)}
                ),
                # Decision-level tabletop task: objects are 3-4 px wide at 64x64, so keep
                # 128x128. The navigation recipe, adapted (docs/mini-protocol.md):
                # a feedforward policy on ~10k DART-noised oracle decisions (15% a random
                # pick when the hand is empty, a random place when holding; the oracle
                # labels every state), 8 epochs, +-2 px shift, then one DAgger round of 200
                # episodes. Every agent acts among the env's action_mask (docs/mini-protocol.md).
                "rearrange": MappingProxyType(
                    {
                        "env.resolution": 128,
                        "il.demos": 1600,
                        "il.demo_noise": 0.15,
                        "il.class_weighting": "none",
                        "il.shift_px": 2,
                        "il.lr": 5e-4,
                        "il.batch_episodes": 32,
                        "il.epochs": 8,
                        "il.dagger_iterations": 1,
                        "il.dagger_episodes": 200,
                        "il.dagger_epochs": 2,
                        "il.record_envs": 1,  # a ManiSkill scene per env; its env is the bound
                        "eval.splits": (),
                        "eval.difficulties": (),
                        "eval.episodes_per_difficulty": 34,
                        "eval.deterministic": True,
                    }
                ),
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
        env_overrides=MappingProxyType(
            {
                "NavEnvConfig": MappingProxyType(
                    {
                        "env.max_episode_steps": 40,
                        # hard episodes need ~55 oracle steps: a lower cap would fail them
                        "env.eval_max_episode_steps": 100,
                        "env.train_episodes_per_scene": 30,
                        "env.train_scenes": 4,
                    }
                )
            }
        ),
    )
)
