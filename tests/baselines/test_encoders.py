"""ResNet encoders and the RunningMeanAndVar normaliser (baselines/encoders.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from baselines.encoders import (
    BACKBONES,
    ResNet,
    ResNetTrunk,
    RunningMeanAndVar,
    SpaceToDepth,
)


@pytest.mark.parametrize("size", [64, 128])
@pytest.mark.parametrize("channels", [3, 6])
def test_resnet9_output_is_512_at_both_resolutions(size, channels):
    trunk = ResNetTrunk(channels, "resnet9", (size, size))
    assert trunk(torch.zeros(2, channels, size, size)).shape == (2, 512)
    # 32x4x4 at 128 px as the released code; 128x2x2 at 64 px keeps the same 512.
    assert trunk.compression[0].out_channels == (32 if size == 128 else 128)


def test_resnet9_layout_matches_the_released_code():
    net = ResNet(3, "resnet9")
    assert net.stem[1].in_channels == 48 and net.stem[1].out_channels == 32
    assert net.stage_channels == [32, 64, 128, 256]
    assert all(m.num_groups == 16 for m in net.modules() if isinstance(m, torch.nn.GroupNorm))
    acts = net.stages(torch.zeros(1, 3, 128, 128))
    assert [tuple(a.shape[-2:]) for a in acts] == [(32, 32), (16, 16), (8, 8), (4, 4)]
    # Early fusion's 6-channel stem: 1x1 conv 96 -> 32 (docs/reference.md §1).
    assert ResNet(6, "resnet9").stem[1].in_channels == 96


@pytest.mark.parametrize("backbone", sorted(BACKBONES))
def test_deeper_backbones_at_128px(backbone):
    trunk = ResNetTrunk(3, backbone, (128, 128))
    assert trunk(torch.zeros(1, 3, 128, 128)).shape == (1, 512)
    expected = {"resnet9": 256, "resnet18": 256, "resnet50": 1024}[backbone]
    assert trunk.backbone.final_channels == expected


def test_3d_trunk_and_edge_input():
    trunk3d = ResNetTrunk(3, "resnet9", (64, 64), dims=3, depth=2)
    assert trunk3d(torch.zeros(1, 3, 2, 64, 64)).shape == (1, 512)
    edge = ResNetTrunk(3, "resnet9", (64, 128))
    assert edge(torch.zeros(1, 3, 64, 128)).shape == (1, 512)


def test_bad_resolution_raises():
    with pytest.raises(ValueError, match="multiple of 32"):
        ResNetTrunk(3, "resnet9", (100, 100))


def test_space_to_depth_matches_reference_layout():
    x = torch.arange(2 * 3 * 8 * 8, dtype=torch.float32).reshape(2, 3, 8, 8)
    ref = x.view(2, 3, 2, 4, 2, 4).permute(0, 3, 5, 1, 2, 4).reshape(2, 48, 2, 2)
    assert torch.equal(SpaceToDepth()(x), ref)


def test_running_mean_and_var_pools_batches():
    gen = np.random.default_rng(0)
    a = torch.from_numpy(gen.normal(2.0, 3.0, (8, 2, 4, 4)).astype(np.float32))
    b = torch.from_numpy(gen.normal(-1.0, 0.5, (4, 2, 4, 4)).astype(np.float32))
    norm = RunningMeanAndVar(2).train()
    norm(a)
    norm(b)
    # habitat weights each update by its batch size, with per-batch (population) statistics
    ma, mb = a.mean(dim=(0, 2, 3)), b.mean(dim=(0, 2, 3))
    va, vb = a.var(dim=(0, 2, 3), unbiased=False), b.var(dim=(0, 2, 3), unbiased=False)
    mean = (8 * ma + 4 * mb) / 12
    var = (8 * va + 4 * vb + (mb - ma) ** 2 * 8 * 4 / 12) / 12
    assert torch.allclose(norm._mean.flatten(), mean, atol=1e-5)
    assert torch.allclose(norm._var.flatten(), var, atol=1e-4)
    norm.eval()
    out = norm(b)
    expected = (b - mean.view(1, 2, 1, 1)) / var.clamp_min(1e-2).sqrt().view(1, 2, 1, 1)
    assert torch.allclose(out, expected, atol=1e-5)
    assert int(norm._count) == 12
