"""Visual encoders of the learned agents: FGPrompt's GroupNorm ResNets and their input stage.

The layout follows the released FGPrompt code (docs/reference.md §1, ``src/resnet.py`` and
``src/models.py``): a SpaceToDepth(4x4) stem and a 1x1 convolution, four residual stages of
widths 32/64/128/256 (x4 for ResNet50's bottlenecks) at strides 1,2,2,2, GroupNorm(16)
everywhere, then a 3x3 compression convolution whose channel count keeps the flattened
output at 512 values whatever the input resolution (32x4x4 at 128 px, 128x2x2 at 64 px),
so one code path serves the paper's 128x128 and the CPU profile's 64x64. Images are
normalised as habitat does: /255, then a per-channel :class:`RunningMeanAndVar`.

``dims=3`` builds the same network from 3D convolutions for the early-fusion "3D stack"
ablation (paper Table "How to perform early fusion?"): the two images lie on a depth axis
of size 2, which no stride reduces.

Example:
    >>> trunk = ResNetTrunk(in_channels=3, backbone="resnet9", image_hw=(64, 64))
    >>> trunk(torch.zeros(2, 3, 64, 64)).shape
    torch.Size([2, 512])
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from benchmark.core.errors import UnknownNameError

#: docs/reference.md §1: ResNet(in_ch, 32, ngroups=16, ...); the stem divides H and W by 4.
BASE_PLANES = 32
NGROUPS = 16
STEM_FACTOR = 4
#: Stem x4, then three stride-2 stages: 1/32 of the input side (128 px -> 4x4).
SPATIAL_COMPRESS = 32
#: docs/reference.md §1: compression to 32x4x4 = 512 at 128 px (``after_compression_flat_size``).
COMPRESSED_SIZE = 512

# name -> (block kind, blocks per stage); docs/reference.md §1 and ``src/resnet.py``.
BACKBONES: dict[str, tuple[str, tuple[int, ...]]] = {
    "resnet9": ("basic", (1, 1, 1, 1)),
    "resnet18": ("basic", (2, 2, 2, 2)),
    "resnet50": ("bottleneck", (3, 4, 6, 3)),
}


class RunningMeanAndVar(nn.Module):
    """Per-channel running mean and variance normaliser (habitat-baselines' ``ddppo`` one).

    In training mode every call folds the batch statistics into the running ones (Chan et
    al.'s parallel update); in eval mode it only normalises. The variance is floored at
    1e-2 as in habitat, so constant inputs are not blown up. Statistics are not
    all-reduced across processes: the DD-PPO trainer owns distribution.
    """

    def __init__(self, n_channels: int):
        super().__init__()
        self.register_buffer("_mean", torch.zeros(1, n_channels, 1, 1))
        self.register_buffer("_var", torch.zeros(1, n_channels, 1, 1))
        self.register_buffer("_count", torch.zeros(()))

    def forward(self, x: Tensor) -> Tensor:
        """Normalise ``x`` of shape (N, C, H, W); update the statistics when training."""
        if self.training:
            flat = x.detach().transpose(0, 1).reshape(x.shape[1], -1)
            new_mean = flat.mean(-1).view(1, -1, 1, 1)
            new_var = flat.var(-1, unbiased=False).view(1, -1, 1, 1)
            n = torch.full_like(self._count, x.shape[0])
            total = self._count + n
            m2 = (
                self._var * self._count
                + new_var * n
                + (new_mean - self._mean).pow(2) * self._count * n / total
            )
            self._mean.copy_((self._count * self._mean + n * new_mean) / total)
            self._var.copy_(m2 / total)
            self._count.add_(n)
        inv_std = torch.rsqrt(self._var.clamp_min(1e-2))
        return torch.addcmul(-self._mean * inv_std, x, inv_std)


class ImageNormalizer(nn.Module):
    """uint8 NHWC images -> float NCHW, /255, then :class:`RunningMeanAndVar`.

    As the released code does (docs/reference.md §1).
    """

    def __init__(self, n_channels: int = 3):
        super().__init__()
        self.running = RunningMeanAndVar(n_channels)

    def forward(self, images: Tensor) -> Tensor:
        """``images`` (N, H, W, C) uint8 (or float in 0..255) -> (N, C, H, W) float."""
        x = images.permute(0, 3, 1, 2).float().div_(255.0)
        return self.running(x)


def _conv(dims: int) -> type[nn.Module]:
    return nn.Conv2d if dims == 2 else nn.Conv3d


def _stride(stride: int, dims: int) -> int | tuple[int, ...]:
    # The depth axis of the 3D stack holds just the two images: never stride it.
    return stride if dims == 2 else (1, stride, stride)


class SpaceToDepth(nn.Module):
    """Fold each 4x4 pixel block into channels: (N, C, [D,] H, W) -> (N, 16C, [D,] H/4, W/4)."""

    def forward(self, x: Tensor) -> Tensor:
        *lead, h, w = x.shape
        f = STEM_FACTOR
        x = x.reshape(*lead, h // f, f, w // f, f)
        # (N, C, [D,] h, f, w, f) -> (N, f, f, C, [D,] h, w), the released code's order.
        k = len(lead)
        perm = (0, k + 1, k + 3, *range(1, k), k, k + 2)
        x = x.permute(*perm)
        return x.reshape(lead[0], f * f * lead[1], *lead[2:], h // f, w // f)


class BlurPool(nn.Module):
    """Fixed [1,2,1]x[1,2,1] depthwise blur then stride: the bottleneck's anti-aliased stride."""

    def __init__(self, channels: int, stride: int = 2):
        super().__init__()
        a = torch.tensor([1.0, 2.0, 1.0])
        kernel = (a[:, None] * a[None, :]) / 16.0
        self.register_buffer("kernel", kernel.expand(channels, 1, 3, 3).clone())
        self.stride = stride

    def forward(self, x: Tensor) -> Tensor:
        return nn.functional.conv2d(
            x, self.kernel, stride=self.stride, padding=1, groups=x.shape[1]
        )


def _downsample(inplanes: int, outplanes: int, stride: int, dims: int) -> nn.Module | None:
    if stride == 1 and inplanes == outplanes:
        return None
    layers: list[nn.Module] = []
    if stride != 1 and dims == 2:
        layers.append(nn.AvgPool2d(3, stride, padding=1))
    elif stride != 1:  # pool H and W only: the depth axis (2 images) is shorter than 3
        layers.append(nn.AvgPool3d((1, 3, 3), _stride(stride, dims), padding=(0, 1, 1)))
    layers += [_conv(dims)(inplanes, outplanes, 1, bias=False), nn.GroupNorm(NGROUPS, outplanes)]
    return nn.Sequential(*layers)


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with GroupNorm and an AvgPool/1x1 shortcut (``src/resnet.py``)."""

    expansion = 1

    def __init__(self, inplanes: int, planes: int, stride: int = 1, dims: int = 2):
        super().__init__()
        conv = _conv(dims)
        self.convs = nn.Sequential(
            conv(inplanes, planes, 3, stride=_stride(stride, dims), padding=1, bias=False),
            nn.GroupNorm(NGROUPS, planes),
            nn.ReLU(True),
            conv(planes, planes, 3, padding=1, bias=False),
            nn.GroupNorm(NGROUPS, planes),
        )
        self.downsample = _downsample(inplanes, planes, stride, dims)

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        return torch.relu(self.convs(x) + identity)


class Bottleneck(nn.Module):
    """1x1 -> 3x3 -> (BlurPool stride) -> 1x1 x4 with GroupNorm, as ``src/resnet.py``'s."""

    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1, dims: int = 2):
        super().__init__()
        if dims != 2:
            raise ValueError("bottleneck blocks are 2D only (the 3D stack uses ResNet9)")
        out = planes * self.expansion
        layers: list[nn.Module] = [
            nn.Conv2d(inplanes, planes, 1, bias=False),
            nn.GroupNorm(NGROUPS, planes),
            nn.ReLU(True),
            nn.Conv2d(planes, planes, 3, padding=1, bias=False),
            nn.GroupNorm(NGROUPS, planes),
            nn.ReLU(True),
        ]
        if stride != 1:
            layers.append(BlurPool(planes, stride))
        layers += [nn.Conv2d(planes, out, 1, bias=False), nn.GroupNorm(NGROUPS, out)]
        self.convs = nn.Sequential(*layers)
        self.downsample = _downsample(inplanes, out, stride, dims)

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        return torch.relu(self.convs(x) + identity)


class ResNet(nn.Module):
    """FGPrompt's GroupNorm ResNet: SpaceToDepth stem and four stages.

    Attributes:
        stem: SpaceToDepth -> 1x1 conv (16*in_channels -> 32) -> GroupNorm -> ReLU.
        layers: the four stages; mid fusion modulates their outputs one by one.
        stage_channels: output channels of each stage (32/64/128/256 for ResNet9).
        final_channels: channels of the last stage.
    """

    def __init__(self, in_channels: int, backbone: str = "resnet9", dims: int = 2):
        super().__init__()
        if backbone not in BACKBONES:
            raise UnknownNameError("backbone", backbone, BACKBONES)
        kind, blocks = BACKBONES[backbone]
        block = BasicBlock if kind == "basic" else Bottleneck
        self.dims = dims
        self.stem = nn.Sequential(
            SpaceToDepth(),
            _conv(dims)(in_channels * STEM_FACTOR**2, BASE_PLANES, 1, bias=False),
            nn.GroupNorm(NGROUPS, BASE_PLANES),
            nn.ReLU(True),
        )
        self.layers = nn.ModuleList()
        self.stage_channels: list[int] = []
        inplanes = BASE_PLANES
        for i, n in enumerate(blocks):
            planes = BASE_PLANES * 2**i
            stage = [block(inplanes, planes, 1 if i == 0 else 2, dims)]
            inplanes = planes * block.expansion
            stage += [block(inplanes, planes, 1, dims) for _ in range(n - 1)]
            self.layers.append(nn.Sequential(*stage))
            self.stage_channels.append(inplanes)
        self.final_channels = inplanes

    def forward(self, x: Tensor) -> Tensor:
        x = self.stem(x)
        for layer in self.layers:
            x = layer(x)
        return x

    def stages(self, x: Tensor) -> list[Tensor]:
        """The output of every stage (the goal prompts of mid fusion)."""
        x = self.stem(x)
        out = []
        for layer in self.layers:
            x = layer(x)
            out.append(x)
        return out


def final_spatial(image_hw: tuple[int, int], depth: int | None = None) -> tuple[int, ...]:
    """Spatial shape of the last stage for an input of ``image_hw`` (and 3D ``depth``)."""
    h, w = image_hw
    if h % SPATIAL_COMPRESS or w % SPATIAL_COMPRESS:
        raise ValueError(f"image size {image_hw} must be a multiple of {SPATIAL_COMPRESS}")
    hw = (h // SPATIAL_COMPRESS, w // SPATIAL_COMPRESS)
    return hw if depth is None else (depth, *hw)


def compression(in_channels: int, spatial: tuple[int, ...], dims: int = 2) -> nn.Sequential:
    """3x3 conv to ``round(512 / spatial numel)`` channels, GroupNorm(1), ReLU, flatten.

    The channel formula is the released code's (``make_resnet_encoder``), so the output has
    512 values at 128 px (32x4x4) and at 64 px (128x2x2).
    """
    channels = round(COMPRESSED_SIZE / math.prod(spatial))
    return nn.Sequential(
        _conv(dims)(in_channels, channels, 3, padding=1, bias=False),
        nn.GroupNorm(1, channels),
        nn.ReLU(True),
        nn.Flatten(),
    )


class ResNetTrunk(nn.Module):
    """ResNet followed by the compression head: normalised images -> (N, ~512) features.

    Args:
        in_channels: input channels (3 for one RGB image, 6 for early fusion's concat).
        backbone: ``resnet9`` (paper), ``resnet18`` or ``resnet50``.
        image_hw: input height and width, multiples of 32 (128x128 paper, 64x64 CPU).
        dims: 2, or 3 for the 3D-stack ablation (then inputs are (N, C, depth, H, W)).
        depth: size of the depth axis when ``dims == 3``.
    """

    def __init__(
        self,
        in_channels: int,
        backbone: str = "resnet9",
        image_hw: tuple[int, int] = (128, 128),
        dims: int = 2,
        depth: int | None = None,
    ):
        super().__init__()
        self.backbone = ResNet(in_channels, backbone, dims)
        spatial = final_spatial(image_hw, depth if dims == 3 else None)
        self.compression = compression(self.backbone.final_channels, spatial, dims)
        self.out_features = round(COMPRESSED_SIZE / math.prod(spatial)) * math.prod(spatial)

    def forward(self, x: Tensor) -> Tensor:
        return self.compression(self.backbone(x))


def fc_relu(in_features: int, out_features: int) -> nn.Sequential:
    """The visual/goal embedding head: Linear + ReLU (docs/reference.md §1: FC 512 -> 128)."""
    return nn.Sequential(nn.Linear(in_features, out_features), nn.ReLU(True))
