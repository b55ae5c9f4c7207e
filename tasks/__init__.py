"""Environments of the suite, registered in one place.

Every task is registered twice: in the suite's registry (short name used by
``benchmark run --task``) and with gymnasium (``gymnasium.make("fgbench/ImageNav-v0")``).
Entry points are lazy strings, so importing this package imports no simulator. Each
task's env class implements the task contract (``tasks/contract.py``); its ``env`` section
of the run config is ``env_config`` (``tasks/configs.py``).
"""

from __future__ import annotations

import gymnasium

from benchmark.core.registry import register_task

_NAV_ENV = "tasks.configs:NavEnvConfig"
_NAV_SPLITS = (
    ("houses", "val"),
    ("houses-large", "val"),
    ("houses-novel", "val"),
    ("houses-pybullet", "val"),
)

_TASKS = (
    dict(
        name="imagenav",
        gym_id="fgbench/ImageNav-v0",
        entry_point="tasks.imagenav:ImageNavEnv",
        description="ImageNav on procedural MiniWorld houses: 1 RGB camera, goal at the goal pose",
        renderer="egl",
        eval_splits=_NAV_SPLITS,
        env_config=_NAV_ENV,
    ),
    dict(
        name="imagenav-pano",
        gym_id="fgbench/ImageNavPano-v0",
        entry_point="tasks.imagenav_variants:ImageNavPanoEnv",
        description="panoramic ImageNav: front/left/right/back cameras, goal = front view",
        renderer="egl",
        eval_splits=_NAV_SPLITS,
        env_config=_NAV_ENV,
    ),
    dict(
        name="imagenav-perturbed",
        gym_id="fgbench/ImageNavPerturbed-v0",
        entry_point="tasks.imagenav_variants:ImageNavPerturbedEnv",
        description="ImageNav, perturbed goal camera: height U(0.8,1.5) m, pitch +-5, HFOV 60-120",
        renderer="egl",
        eval_splits=(("houses", "val"),),
        env_config=_NAV_ENV,
    ),
    dict(
        name="imagenav-nobg",
        gym_id="fgbench/ImageNavNoBackground-v0",
        entry_point="tasks.imagenav_nobg:ImageNavNoBackgroundEnv",
        description="ImageNav, goal image without background: walls, floors and ceilings "
        "zeroed, objects and pictures kept (paper supp. Table 6)",
        renderer="egl",
        eval_splits=(("houses", "val"),),
        env_config=_NAV_ENV,
    ),
    dict(
        name="instance-imagenav",
        gym_id="fgbench/InstanceImageNav-v0",
        entry_point="tasks.instance_imagenav:InstanceImageNavEnv",
        description="instance ImageNav: reach the object instance in the goal image "
        "(same-category distractors; goal camera height 0.8-1.5 m, pitch +-5, HFOV 60-120)",
        renderer="egl",
        eval_splits=(("houses", "val"),),
        env_config=_NAV_ENV,
    ),
    dict(
        name="rearrange",
        gym_id="fgbench/Rearrange-v0",
        entry_point="tasks.rearrange:RearrangeEnv",
        description="ManiSkill3 tabletop rearrangement: Panda restores the goal image's layout",
        renderer="vulkan",
        eval_splits=(("tabletop", "val"),),
        env_config="tasks.configs:RearrangeEnvConfig",
        # The paper's rearrangement baseline is imitation-trained (DAgger; docs/reference.md §4).
        default_trainer="dagger",
    ),
)

for _task in _TASKS:
    _spec = register_task(**_task)
    if _spec.gym_id not in gymnasium.registry:
        gymnasium.register(id=_spec.gym_id, entry_point=_spec.entry_point)
