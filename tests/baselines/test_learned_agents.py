"""Registry and build of the learned agents (baselines/agents.py, baselines/__init__.py)."""

from __future__ import annotations

import gymnasium
import pytest

from baselines.agents import VARIANTS, build, nav_observation_space, parameter_count
from benchmark.core.errors import UnknownNameError
from benchmark.core.registry import AGENTS, load_builtins

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out

ACTIONS = gymnasium.spaces.Discrete(4)


def test_registered_variants_are_the_built_ones():
    load_builtins()
    for name, variants in VARIANTS.items():
        spec = AGENTS.get(name)
        assert set(spec.variants) == set(variants), name
        assert spec.entry_point == "baselines.agents:build"
        assert spec.param_counter == "baselines.agents:parameter_count"


def test_unknown_names_raise_with_the_valid_ones():
    space = nav_observation_space(64)
    with pytest.raises(UnknownNameError, match="depth2"):
        build("mf", "depth3", space, ACTIONS, device="cpu")
    with pytest.raises(UnknownNameError):
        build("vit", "default", space, ACTIONS, device="cpu")
    with pytest.raises(UnknownNameError, match="matcher"):
        build("ef", "default", space, ACTIONS, device="cpu", matcher="opencv")


def test_overrides_reach_the_fusion_block():
    space = nav_observation_space(64)
    sf = build("sf", "default", space, ACTIONS, device="cpu", matcher="torch")
    assert type(sf.fusion.matcher).__name__ == "TorchSIFTMatcher"
    mf = build("mf", "default", space, ACTIONS, device="cpu", backbone="resnet18", layers=(1,))
    assert mf.fusion.layers == (1,) and len(mf.fusion.obs_net.layers[0]) == 2


def test_parameter_counts_follow_the_architecture():
    counts = {n: parameter_count(n) for n in VARIANTS}
    # one shared trunk: fewer parameters than two separate ones
    assert counts["tied"] < counts["baseline"]
    # the paper's headline: EF-R9 is the smallest, ~1/50 of OVRL-V2's ViT-Base (~86M)
    assert counts["ef"] == min(counts.values())
    assert 1.0e6 < counts["ef"] < 86e6 / 40
    assert parameter_count("mf", "depth1") < parameter_count("mf", "depth4")
    assert parameter_count("baseline", "r50") > parameter_count("baseline", "r18")


def test_mismatched_goal_space_is_rejected():
    space = gymnasium.spaces.Dict(
        {
            "rgb": gymnasium.spaces.Box(0, 255, (64, 64, 3), "uint8"),
            "imagegoal": gymnasium.spaces.Box(0, 255, (128, 128, 3), "uint8"),
        }
    )
    with pytest.raises(ValueError, match="one size"):
        build("ef", "default", space, ACTIONS, device="cpu")


def test_policy_agent_temperature_sharpens_sampling_and_masks_apply():
    import numpy as np
    import torch

    from baselines.policy_agent import PolicyAgent

    space = nav_observation_space(64)
    torch.manual_seed(0)
    policy = build("ef", "default", space, ACTIONS, device="cpu", memory="none", prev_action=False)
    with torch.no_grad():
        policy.actor.bias.copy_(torch.tensor([0.0, 1.0, 0.0, 0.0]))
        policy.actor.weight.zero_()
    obs = {k: np.zeros(s.shape, dtype=np.uint8) for k, s in space.items()}

    def draws(agent, info, n=200):
        agent.reset(None, seed=0)
        return [agent.act(obs, info) for _ in range(n)]

    warm = draws(PolicyAgent(policy, deterministic=False, temperature=1.0), {})
    cold = draws(PolicyAgent(policy, deterministic=False, temperature=0.05), {})
    assert 0.3 < np.mean(np.array(warm) == 1) < 0.7 and set(cold) == {1}
    assert draws(PolicyAgent(policy, deterministic=False), {}) == warm  # seeded per episode
    masked = {"action_mask": np.array([True, False, True, True])}
    # cold sampling would always pick 1; masked, it spreads over the allowed (equal) logits
    assert set(draws(PolicyAgent(policy, deterministic=False, temperature=0.05), masked)) == {
        0,
        2,
        3,
    }
    greedy = PolicyAgent(policy)
    greedy.reset(None, seed=0)
    assert greedy.act(obs, {}) == 1 and greedy.act(obs, masked) != 1
    with pytest.raises(ValueError, match="temperature"):
        PolicyAgent(policy, temperature=0.0)


def test_undoing_class_weights_rescales_the_sampled_probabilities():
    """With weights w the offset -log w divides each action's odds by its weight: an action
    weighted 4x as much as the others is sampled 4x less often relative to them."""
    import numpy as np
    import torch

    from baselines.policy_agent import PolicyAgent, class_weight_offset

    space = nav_observation_space(64)
    policy = build("ef", "default", space, ACTIONS, device="cpu", memory="none", prev_action=False)
    with torch.no_grad():  # uniform logits: every action 1/4
        policy.actor.bias.zero_()
        policy.actor.weight.zero_()
    obs = {k: np.zeros(s.shape, dtype=np.uint8) for k, s in space.items()}
    offset = class_weight_offset([4.0, 1.0, 1.0, 1.0])
    assert offset[0] == pytest.approx(-np.log(4.0)) and offset[1] == 0.0
    assert class_weight_offset(None) is None
    agent = PolicyAgent(policy, deterministic=False, logit_offset=offset)
    agent.reset(None, seed=0)
    picks = np.array([agent.act(obs, {}) for _ in range(4000)])
    # p(0) = (1/4) / (1/4 + 3) = 1/13 ~ 0.077 (uncorrected: 0.25)
    assert abs(np.mean(picks == 0) - 1 / 13) < 0.02
    with pytest.raises(ValueError, match="logit_offset"):
        PolicyAgent(policy, logit_offset=[0.0, 0.0])
