"""SIFT matchers for skip fusion: shifted crops match, unrelated images do not."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from baselines.matchers import OpenCVSIFTMatcher, TorchSIFTMatcher, build_matcher
from benchmark.core.seeding import rng

SIZE = 128
SHIFT = (6, 10)  # (dx, dy) of the crop


def _texture(seed, size=SIZE + 32):
    """Smoothed colour noise: rich in blob-like DoG extrema at several scales."""
    noise = rng("matcher-texture", seed).random((size, size, 3)).astype(np.float32)
    img = cv2.GaussianBlur(noise, (0, 0), 2)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def _pairs():
    """Batch of 2: (image, shifted crop of it) and (image, an unrelated image)."""
    big, other = _texture(0), _texture(1)
    dx, dy = SHIFT
    a = big[:SIZE, :SIZE]
    b = big[dy : dy + SIZE, dx : dx + SIZE]
    c = other[:SIZE, :SIZE]
    return torch.from_numpy(np.stack([a, a])), torch.from_numpy(np.stack([b, c]))


def _count(pos):
    return (pos[..., 0] >= 0).sum(dim=1).tolist()


def _displacement(pos):
    ok = pos[:, 0] >= 0
    return (pos[ok, :2] - pos[ok, 2:]) * SIZE  # point in image 0 minus point in image 1


@pytest.fixture(scope="module")
def pair():
    return _pairs()


@pytest.mark.parametrize(
    "matcher_cls", [OpenCVSIFTMatcher, pytest.param(TorchSIFTMatcher, marks=pytest.mark.e2e)]
)
def test_many_matches_on_a_shifted_crop_few_on_unrelated(matcher_cls, pair):
    images0, images1 = pair
    pos, desc = matcher_cls().match(images0, images1, return_descriptors=True)
    assert pos.shape == (2, 128, 4) and desc.shape == (2, 128, 128)
    same, unrelated = _count(pos)
    assert same >= 64, same
    assert unrelated <= 10, unrelated
    d = _displacement(pos[0])
    correct = ((d - torch.tensor(SHIFT, dtype=torch.float32)).norm(dim=1) < 1.5).float().mean()
    assert correct > 0.9
    valid = pos[..., 0] >= 0
    assert ((pos[valid] >= 0) & (pos[valid] <= 1)).all()
    assert (pos[~valid] == -1).all() and (desc[~valid] == -1).all()


def test_both_matchers_agree_on_an_easy_pair(pair):
    images0, images1 = pair
    shifts = []
    for name in ("opencv", "torch"):
        pos = build_matcher(name).match(images0[:1], images1[:1])
        assert _count(pos)[0] >= 64
        shifts.append(_displacement(pos[0]).median(dim=0).values)
    assert torch.allclose(shifts[0], shifts[1], atol=0.5)
    assert torch.allclose(shifts[0], torch.tensor(SHIFT, dtype=torch.float32), atol=0.5)


def test_blank_images_give_only_padding():
    blank = torch.full((2, 64, 64, 3), 127, dtype=torch.uint8)
    for m in (OpenCVSIFTMatcher(), TorchSIFTMatcher()):
        assert (m.match(blank, blank) == -1).all()


def test_matchers_pickle_without_their_native_objects():
    import pickle

    m = OpenCVSIFTMatcher()
    m.extract(torch.zeros(1, 64, 64, 3, dtype=torch.uint8))
    assert pickle.loads(pickle.dumps(m))._sift is None


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_torch_matcher_on_cuda(pair):
    images0, images1 = pair
    pos = TorchSIFTMatcher().match(images0.cuda(), images1.cuda())
    assert pos.device.type == "cuda"
    same, unrelated = _count(pos)
    assert same >= 64 and unrelated <= 10
