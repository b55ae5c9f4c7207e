"""Agents of the suite, registered in one place.

Learned agents share one policy interface and differ only in the fusion block
(``baselines/fusion/``); reference agents (random, blind, oracle) need no training and
exist to bound the results: the oracle proves episodes solvable, the blind agent that the
goal is needed.
"""

from __future__ import annotations

from types import MappingProxyType as _ro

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
    variants=_ro({"default": "ResNet9 (paper)", "r18": "ResNet18", "r50": "ResNet50"}),
    param_counter=_COUNT,
)
register_agent(
    name="tied",
    entry_point="baselines.agents:build",
    description="late fusion with one shared encoder for goal and observation",
    param_counter=_COUNT,
)
register_agent(
    name="ef",
    entry_point="baselines.agents:build",
    description="FGPrompt-EF early fusion: goal and observation stacked before one ResNet",
    variants=_ro(
        {
            "default": "channel concat, ResNet9 (paper)",
            "edge": "edge concat (side by side)",
            "stack3d": "3D stack: a depth axis and 3D convolutions",
            "r18": "channel concat, ResNet18",
            "r50": "channel concat, ResNet50",
        }
    ),
    param_counter=_COUNT,
)
register_agent(
    name="mf",
    entry_point="baselines.agents:build",
    description="FGPrompt-MF mid fusion: FiLM of observation stages by goal activations",
    variants=_ro(
        {
            "default": "fine-grained/high-res. FiLM (1x1 convs) on stage 1 (paper's MF)",
            "depth1": "FiLM on the first stage only (= default)",
            "depth2": "FiLM on the first 2 stages",
            "depth4": "FiLM on all 4 stages (the released code's film_layers)",
            "layer1": "a single FiLM layer at stage 1",
            "layer2": "a single FiLM layer at stage 2",
            "layer3": "a single FiLM layer at stage 3",
            "layer4": "a single FiLM layer at stage 4",
            "semantic": "semantic mapping: pooled goal activations per stage",
            "semantic-last": "semantic mapping from the last-layer goal embedding",
            "attention": "self-attention in place of FiLM (supp. D)",
        }
    ),
    param_counter=_COUNT,
)
register_agent(
    name="sf",
    entry_point="baselines.agents:build",
    description="skip fusion: late fusion plus keypoint matches (SIFT; paper: SuperGlue)",
    variants=_ro(
        {
            "default": "match positions (x0,y0,x1,y1), OpenCV SIFT",
            "descriptors": "matched descriptors",
            "both": "positions and descriptors",
            "torch": "match positions, batched torch (kornia) SIFT",
        }
    ),
    param_counter=_COUNT,
)
