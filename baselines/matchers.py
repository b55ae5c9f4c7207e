"""Keypoint matchers for skip fusion (FGPrompt-SF), needing no downloaded weights.

The paper matches with SuperPoint + SuperGlue (docs/reference.md §1: nms 4, threshold 0.005,
indoor weights, 20 Sinkhorn iterations, keep confidence > 0.8, top 128). This suite cannot:
their pretrained weights cannot be downloaded here, and the released code has the
``Matching`` import commented out, so its SF does not run as released. The paper's own
alternative is SIFT (supp. C, Table 1: SIFT on CPU at 20 FPS vs SuperPoint+SuperGlue on
GPU at 400 FPS). Two SIFT matchers with one interface stand in:

- :class:`OpenCVSIFTMatcher`: OpenCV SIFT, one image at a time on CPU, with Lowe's ratio
  test (brute-force k=2 nearest neighbours).
- :class:`TorchSIFTMatcher`: kornia's batched scale-space SIFT
  (``SIFTFeatureScaleSpace``, pyramid backend) and a batched ratio test in torch; runs on
  the device of its input, CPU or GPU. It builds kornia modules only (no pretrained net).

``match(images0, images1)`` returns the top-k (128) matches of each pair, best ratio first,
as normalised ``(x0, y0, x1, y1)`` (x / W, y / H; point 0 in ``images0``) padded with -1:
the paper's ``z_k`` (Eq. for skip fusion). The released code puts the goal image first;
the policy passes the observation first, which only permutes the features the FC reads.
With ``return_descriptors=True`` it also returns each match's mean descriptor (the two
unit-norm SIFT descriptors averaged, supp. C's "descriptors" representation), -1 padded.

Example:
    >>> m = OpenCVSIFTMatcher()
    >>> img = torch.zeros(1, 64, 64, 3, dtype=torch.uint8)
    >>> m.match(img, img).shape
    torch.Size([1, 128, 4])
"""

from __future__ import annotations

from typing import Any, NamedTuple

import cv2
import numpy as np
import torch
from torch import Tensor

from benchmark.core.errors import UnknownNameError

#: docs/reference.md §1 (released ``FeatureMatchingModule``): top 128 matches -> 512 values.
TOP_K = 128
#: Lowe (2004) rejects a match when nearest / second-nearest distance > 0.8.
RATIO = 0.8
#: Keypoints kept per image; a 128 px indoor view yields far fewer than this.
MAX_FEATURES = 512
DESCRIPTOR_SIZE = 128


class Features(NamedTuple):
    """Padded keypoints of a batch: xy (B, N, 2) pixels, unit descriptors (B, N, D), valid."""

    xy: Tensor
    descriptors: Tensor
    valid: Tensor


def trim(features: Features) -> Features:
    """Drop the padding columns that no sample uses (at least 2 stay: the ratio test).

    Features are padded to ``MAX_FEATURES`` (512) keypoints; a 64 px view has tens. Padding
    is masked out of the ratio test, so the matches are the same, and the nearest-neighbour
    search costs (used keypoints)^2 instead of 512^2 per pair."""
    cols = features.valid.any(dim=0).nonzero()
    used = int(cols.max()) + 1 if len(cols) else 0  # the last used column, wherever it is
    n = min(features.valid.shape[1], max(used, 2))
    return Features(*(t[:, :n] for t in features))


class _Matcher:
    """Shared batched ratio test and output packing; subclasses implement :meth:`extract`."""

    def __init__(self, top_k: int = TOP_K, ratio: float = RATIO, max_features: int = MAX_FEATURES):
        self.top_k, self.ratio, self.max_features = top_k, ratio, max_features

    def extract(self, images: Tensor) -> Features:  # pragma: no cover - abstract
        """uint8 images (B, H, W, 3) -> padded :class:`Features` on the images' device."""
        raise NotImplementedError

    def match(
        self, images0: Tensor, images1: Tensor, return_descriptors: bool = False
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Match each image of ``images0`` with the same-index image of ``images1``."""
        hw = (images0.shape[1], images0.shape[2])
        return self.match_features(
            self.extract(images0), self.extract(images1), hw, return_descriptors
        )

    def match_features(
        self,
        f0: Features,
        f1: Features,
        image_hw: tuple[int, int],
        return_descriptors: bool = False,
    ) -> Tensor | tuple[Tensor, Tensor]:
        """The ratio test over padded features, batched; see the module docstring."""
        f0, f1 = trim(f0), trim(f1)
        ratio, idx1, ok = self._nearest(f0, f1)
        b, n = ratio.shape
        k = min(self.top_k, n)
        order = ratio.masked_fill(~ok, float("inf")).argsort(dim=1, stable=True)[:, :k]
        keep = ok.gather(1, order)
        xy0 = f0.xy.gather(1, order[..., None].expand(b, k, 2))
        xy1 = f1.xy.gather(1, idx1.gather(1, order)[..., None].expand(b, k, 2))
        scale = f0.xy.new_tensor([image_hw[1], image_hw[0]] * 2)
        pos = torch.cat((xy0, xy1), dim=2) / scale
        out = pos.new_full((b, self.top_k, 4), -1.0)
        out[:, :k] = torch.where(keep[..., None], pos, out[:, :k])
        if not return_descriptors:
            return out
        d = f0.descriptors.shape[-1]
        d0 = f0.descriptors.gather(1, order[..., None].expand(b, k, d))
        d1 = f1.descriptors.gather(1, idx1.gather(1, order)[..., None].expand(b, k, d))
        desc = out.new_full((b, self.top_k, d), -1.0)
        desc[:, :k] = torch.where(keep[..., None], (d0 + d1) / 2, desc[:, :k])
        return out, desc

    def _nearest(self, f0: Features, f1: Features) -> tuple[Tensor, Tensor, Tensor]:
        # Two nearest neighbours in f1 of every f0 descriptor, padding excluded.
        # Exact distances, not the |a|^2 + |b|^2 - 2ab shortcut: near-identical descriptors
        # (true matches) would otherwise get ratios of rounding noise, whose order depends
        # on the batch's padded size.
        dist = torch.cdist(
            f0.descriptors.float(),
            f1.descriptors.float(),
            compute_mode="donot_use_mm_for_euclid_dist",
        )
        dist = dist.masked_fill(~f1.valid[:, None, :], float("inf"))
        if dist.shape[2] < 2:  # fewer than two candidates: no ratio test possible
            empty = torch.zeros(dist.shape[:2], dtype=torch.bool, device=dist.device)
            return dist.new_ones(dist.shape[:2]), dist.new_zeros(dist.shape[:2]).long(), empty
        top, idx = dist.topk(2, dim=2, largest=False)
        ratio = top[..., 0] / top[..., 1].clamp_min(1e-12)
        ok = f0.valid & torch.isfinite(top[..., 1]) & (top[..., 0] < self.ratio * top[..., 1])
        return ratio, idx[..., 0], ok


class OpenCVSIFTMatcher(_Matcher):
    """OpenCV SIFT per image (CPU) and the ratio test; OpenCV's default SIFT parameters."""

    def __init__(self, top_k: int = TOP_K, ratio: float = RATIO, max_features: int = MAX_FEATURES):
        super().__init__(top_k, ratio, max_features)
        self._sift: Any = None  # built lazily: cv2 objects neither pickle nor deepcopy

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_sift": None}

    def extract(self, images: Tensor) -> Features:
        if self._sift is None:
            self._sift = cv2.SIFT_create(nfeatures=self.max_features)
        arr = images.detach().cpu().numpy()
        b, n = arr.shape[0], self.max_features
        xy = np.zeros((b, n, 2), np.float32)
        desc = np.zeros((b, n, DESCRIPTOR_SIZE), np.float32)
        valid = np.zeros((b, n), bool)
        for i in range(b):
            gray = cv2.cvtColor(np.ascontiguousarray(arr[i]), cv2.COLOR_RGB2GRAY)
            kps, d = self._sift.detectAndCompute(gray, None)
            m = min(len(kps), n)
            if m == 0:
                continue
            xy[i, :m] = [kp.pt for kp in kps[:m]]
            d = d[:m].astype(np.float32)
            desc[i, :m] = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
            valid[i, :m] = True
        dev = images.device
        return Features(
            torch.from_numpy(xy).to(dev),
            torch.from_numpy(desc).to(dev),
            torch.from_numpy(valid).to(dev),
        )


class TorchSIFTMatcher(_Matcher):
    """kornia's batched DoG scale-space SIFT (pyramid backend) and a batched ratio test.

    The kornia module is built per device on first use and kept out of ``state_dict`` (the
    matcher is not an ``nn.Module``): nothing here is learned or downloaded.
    """

    def __init__(self, top_k: int = TOP_K, ratio: float = RATIO, max_features: int = MAX_FEATURES):
        super().__init__(top_k, ratio, max_features)
        self._sift: dict[str, Any] = {}

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_sift": {}}

    def _module(self, device: torch.device) -> Any:
        key = str(device)
        if key not in self._sift:
            import kornia.feature as kf  # heavy import, only when this matcher is used

            self._sift[key] = kf.SIFTFeatureScaleSpace(
                self.max_features, rootsift=False, descriptor_backend="pyramid", device=device
            ).eval()
        return self._sift[key]

    @torch.no_grad()
    def extract(self, images: Tensor) -> Features:
        import kornia.feature as kf

        x = images.permute(0, 3, 1, 2).float() / 255.0
        gray = (x * x.new_tensor([0.299, 0.587, 0.114])[:, None, None]).sum(1, keepdim=True)
        lafs, _, desc = self._module(images.device)(gray)
        valid = kf.laf_is_filled(lafs)
        xy = kf.get_laf_center(lafs)
        desc = torch.nn.functional.normalize(desc.float(), dim=-1)
        return Features(xy, desc, valid)


MATCHERS = {"opencv": OpenCVSIFTMatcher, "torch": TorchSIFTMatcher}


def build_matcher(name: str, **kwargs: Any) -> _Matcher:
    """``opencv`` or ``torch`` -> a matcher instance."""

    if name not in MATCHERS:
        raise UnknownNameError("matcher", name, MATCHERS)
    return MATCHERS[name](**kwargs)
