"""Agents of the suite, registered in one place.

Learned agents share one policy interface and differ only in the fusion block
(``baselines/fusion/``); reference agents (random, blind, oracle) need no training and
exist to bound the results: the oracle proves episodes solvable, the blind agent that the
goal is needed.
"""

from __future__ import annotations

from baselines.variants import descriptions
from benchmark.core.registry import register_agent

# --- reference agents (no training) -------------------------------------------------
register_agent(
    name="random",
    entry_point="baselines.reference:RandomAgent",
    description="uniformly random actions (seeded per episode)",
    trainable=False,
)
register_agent(
    name="blind",
    entry_point="baselines.reference:BlindAgent",
    description="no goal, no vision: a fixed exploration routine",
    trainable=False,
)
register_agent(
    name="oracle",
    entry_point="baselines.reference:OracleAgent",
    description="shortest-path expert from the task's privileged state; the demonstrator",
    trainable=False,
)

# --- learned agents (docs/reference.md §1; the paper's fusion and ablation tables) ---
_COUNT = "baselines.agents:parameter_count"
register_agent(
    name="baseline",
    entry_point="baselines.agents:build",
    description="late fusion: separate goal and observation ResNet9, embeddings concatenated",
    variants=descriptions("baseline"),
    param_counter=_COUNT,
)
register_agent(
    name="tied",
    entry_point="baselines.agents:build",
    description="late fusion with one shared encoder for goal and observation",
    variants=descriptions("tied"),
    param_counter=_COUNT,
)
register_agent(
    name="ef",
    entry_point="baselines.agents:build",
    description="FGPrompt-EF early fusion: goal and observation stacked before one ResNet",
    variants=descriptions("ef"),
    param_counter=_COUNT,
)
register_agent(
    name="mf",
    entry_point="baselines.agents:build",
    description="FGPrompt-MF mid fusion: FiLM of observation stages by goal activations",
    variants=descriptions("mf"),
    param_counter=_COUNT,
)
register_agent(
    name="sf",
    entry_point="baselines.agents:build",
    description="skip fusion: late fusion plus keypoint matches (SIFT; paper: SuperGlue)",
    variants=descriptions("sf"),
    param_counter=_COUNT,
)
