"""Fusion blocks: FiLM identity, fused-layer selection, early-fusion modes."""

from __future__ import annotations

import gymnasium
import pytest
import torch

from baselines.fusion.early import EarlyFusion
from baselines.fusion.mid import MidFusion, identity_film_cache

SIZE = 64


def _images(n, seed):
    gen = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (n, SIZE, SIZE, 3), generator=gen, dtype=torch.uint8)


@pytest.mark.parametrize("layers", [(0,), (0, 1), (0, 1, 2, 3), (3,)])
@pytest.mark.parametrize("mapping", ["fghr", "semantic", "semantic-last"])
def test_film_with_unit_gamma_zero_beta_is_the_plain_encoder(layers, mapping):
    mf = MidFusion((SIZE, SIZE), 1, layers=layers, mapping=mapping).eval()
    obs, goal = _images(2, 0), _images(2, 1)
    with torch.no_grad():
        cache = identity_film_cache(mf, goal)
        x = mf.obs_norm(obs)
        assert torch.allclose(mf.observation_features(x, cache), mf.observation_features(x, None))
        # and a real goal does modulate the observation features
        real = mf.observation_features(x, mf.encode_goal(goal))
        assert not torch.allclose(real, mf.observation_features(x, None))


def test_fghr_factors_are_per_pixel_and_semantic_per_channel():
    goal = _images(2, 2)
    fghr = MidFusion((SIZE, SIZE), 1, layers=(0, 1), mapping="fghr").eval()
    sem = MidFusion((SIZE, SIZE), 1, layers=(0, 1), mapping="semantic").eval()
    with torch.no_grad():
        shapes_fghr = [tuple(t.shape) for t in fghr.encode_goal(goal)]
        shapes_sem = [tuple(t.shape) for t in sem.encode_goal(goal)]
    # stage 1: 32 channels at 16x16 for 64 px; stage 2: 64 at 8x8
    assert shapes_fghr == [(2, 32, 16, 16)] * 2 + [(2, 64, 8, 8)] * 2
    assert shapes_sem == [(2, 32, 1, 1)] * 2 + [(2, 64, 1, 1)] * 2


def test_mid_fusion_builds_only_the_goal_stages_it_reads():
    assert len(MidFusion((SIZE, SIZE), layers=(0,)).goal_net.layers) == 1
    assert len(MidFusion((SIZE, SIZE), layers=(1, 2)).goal_net.layers) == 3
    assert len(MidFusion((SIZE, SIZE), layers=(0,), mapping="semantic-last").goal_net.layers) == 4
    with pytest.raises(ValueError):
        MidFusion((SIZE, SIZE), layers=(4,))


def test_attention_queries_come_from_the_goal():
    mf = MidFusion((SIZE, SIZE), 1, layers=(0,), mapping="attention").eval()
    with torch.no_grad():
        (query,) = mf.encode_goal(_images(2, 3))
    assert query.shape == (2, 16 * 16, 32)


@pytest.mark.parametrize("mode", ["channel", "edge", "stack3d"])
def test_early_fusion_modes_see_the_goal(mode):
    ef = EarlyFusion((SIZE, SIZE), 1, mode=mode).eval()
    obs = _images(2, 4)[:, None]
    with torch.no_grad():
        a = ef(obs, ef.encode_goal(_images(2, 5)))
        b = ef(obs, ef.encode_goal(_images(2, 6)))
    assert a.shape == (2, 128)
    assert not torch.allclose(a, b)


def test_panoramic_views_are_fused_with_their_own_sample_goal():
    ef = EarlyFusion((SIZE, SIZE), 4).eval()
    views, goal = _images(8, 7).reshape(2, 4, SIZE, SIZE, 3), _images(2, 8)
    with torch.no_grad():
        batched = ef(views, ef.encode_goal(goal))
        alone = [ef(views[i : i + 1], ef.encode_goal(goal[i : i + 1])) for i in range(2)]
    assert torch.allclose(batched, torch.cat(alone), atol=1e-5)
    with pytest.raises(ValueError, match="expected views"):
        ef(views[:, :1], ef.encode_goal(goal))


def _sf_batch(n=4):
    from baselines.agents import build, nav_observation_space, sample_observation

    policy = build("sf", "default", nav_observation_space(64, 1), gymnasium.spaces.Discrete(4))
    obs = sample_observation(nav_observation_space(64, 1), n, "memo")
    goals = obs["imagegoal"]
    return policy, goals.roll(2, dims=2)[:, None], goals  # shifted goals: real matches


def test_skip_fusion_memo_equals_fresh_matching_and_skips_the_matcher(monkeypatch):
    policy, views, goals = _sf_batch()
    fusion = policy.fusion
    fresh = fusion.eval().match_vector(views, goals)
    assert (fresh != -1).any()  # the sampled images do have matches
    # memoised goal keypoints change nothing (the matcher's own matching), and neither does
    # the batch: a pair matched alone (less padding) gives the same vector
    assert torch.equal(fresh, fusion.matcher.match(views[:, 0], goals).flatten(1))
    alone = torch.cat([fusion.match_vector(views[i : i + 1], goals[i : i + 1]) for i in range(4)])
    assert torch.equal(fresh, alone)
    fusion.train()
    first = fusion.match_vector(views, goals)
    calls = []
    extract = fusion.matcher.extract
    monkeypatch.setattr(fusion.matcher, "extract", lambda x: calls.append(len(x)) or extract(x))
    # the same frames in another order: all memo hits, no extraction
    again = fusion.match_vector(views.flip(0), goals.flip(0))
    assert calls == []
    assert torch.allclose(first, fresh) and torch.allclose(again, fresh.flip(0))
    # new views of known goals: the views are extracted, the goals are not
    fusion.match_vector(views.roll(1, dims=3), goals)
    assert calls == [len(goals)]


def test_skip_fusion_trained_with_a_shift_matches_the_unshifted_pair():
    from baselines.trainers.imitation import augment, shift

    policy, views, goals = _sf_batch()
    obs = {"rgb": views[:, 0][None], "imagegoal": goals[None]}  # (T=1, B, H, W, 3)
    policy.train()
    out = augment(policy, obs, 4, torch.Generator().manual_seed(0))
    moved = shift(obs, 4, torch.Generator().manual_seed(0))
    assert torch.equal(out["rgb"], moved["rgb"]) and not torch.equal(out["rgb"], obs["rgb"])
    unshifted = policy.fusion.eval().match_vector(views, goals)
    assert torch.allclose(out["matches"][0], unshifted)
    # the policy's sequence pass uses the given matches, not the shifted pixels'; given the
    # shifted pair's own matches it is the plain pass
    policy.eval()
    with torch.no_grad():
        hidden = policy.initial_hidden(len(goals))
        masks, prev = torch.zeros(1, len(goals)), torch.zeros(1, len(goals), dtype=torch.long)
        given = policy.sequence_forward(out, hidden, prev, masks)[0]
        plain = policy.sequence_forward(moved, hidden, prev, masks)[0]
        own = policy.fusion.match_vector(moved["rgb"][0][:, None], moved["imagegoal"][0])
        same = policy.sequence_forward({**moved, "matches": own[None]}, hidden, prev, masks)[0]
    assert not torch.allclose(given, plain)
    assert torch.equal(same, plain)


def test_skip_fusion_extracts_each_goal_once_and_matches_every_panoramic_view(monkeypatch):
    from baselines.agents import build, nav_observation_space, sample_observation

    space = nav_observation_space(64, 4)
    policy = build("sf", "default", space, gymnasium.spaces.Discrete(4))
    fusion = policy.fusion.eval()
    obs = sample_observation(space, 3, "pano")
    goals = obs["imagegoal"][[0, 0, 1]]  # a goal repeated, as in a BC chunk
    views = obs["rgb"]  # (3, 4, H, W, 3)
    calls = []
    extract = fusion.matcher.extract
    monkeypatch.setattr(fusion.matcher, "extract", lambda x: calls.append(len(x)) or extract(x))
    vector = fusion.match_vector(views, goals)
    assert calls == [12, 2]  # the 3 x 4 views, then the two distinct goals
    per_view = [fusion.matcher.match(views[:, v], goals).flatten(1) for v in range(4)]
    assert torch.equal(vector, torch.stack(per_view, dim=1).flatten(1))


def test_skip_fusion_memo_stops_growing_when_full(monkeypatch):
    import baselines.fusion.skip as skip

    policy, views, goals = _sf_batch()
    fusion = policy.fusion.train()
    row = 128 * 4 * 4  # one match vector: 128 matches x 4 floats
    fusion._memo.limit = 2 * row
    with pytest.warns(UserWarning, match="memo of match vectors is full"):
        first = fusion.match_vector(views, goals)
    assert len(fusion._memo.items) == 2 and fusion._memo.bytes <= fusion._memo.limit
    assert torch.equal(first, fusion.match_vector(views, goals))  # the rest is recomputed
    assert skip.GOAL_MEMO_BYTES < skip.MEMO_BYTES
