"""Trainers, registered in one place.

Each entry point is ``train(cfg, run, *, progress=True) -> make_agent``: it trains into the
run record and returns a picklable factory that rebuilds the trained agent (the evaluation
``Agent`` protocol) from its checkpoint, for the evaluation workers.
"""

from __future__ import annotations

from types import MappingProxyType

from benchmark.core.registry import register_trainer

#: The imitation trainers' policy (and a fine-tune's, which starts from one:
#: ``benchmark.core.fields.IMITATION_POLICY_TRAINERS``): no previous action, whose copy
#: would stand in for the goal (Wen et al., NeurIPS 2020).
_IMITATION_POLICY = MappingProxyType({"prev_action": False})

register_trainer(
    name="ppo",
    entry_point="baselines.trainers.ppo:train",
    description="PPO with FGPrompt/ZER hyper-parameters over vectorised envs",
)
register_trainer(
    name="ddppo",
    entry_point="baselines.trainers.ddppo:train",
    description="decentralised distributed PPO over torch.distributed (launch with torchrun)",
)
register_trainer(
    name="ppo-ft",
    entry_point="baselines.trainers.ppo:fine_tune",
    description="PPO fine-tuning from the same agent's imitation run (critic warm-up first)",
    policy_defaults=_IMITATION_POLICY,
)
register_trainer(
    name="bc",
    entry_point="baselines.trainers.bc:train",
    description="behaviour cloning from oracle demonstrations stored as a LeRobotDataset",
    policy_defaults=_IMITATION_POLICY,
)
register_trainer(
    name="dagger",
    entry_point="baselines.trainers.dagger:train",
    description="DAgger: roll out, relabel with the oracle, aggregate, retrain",
    policy_defaults=_IMITATION_POLICY,
)
