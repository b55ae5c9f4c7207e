"""How a policy's arithmetic runs: precision, memory layout, compilation (``train.*``).

Three settings of a run (``benchmark/core/config.py``, ``TrainConfig``) choose how every
learned sample is computed, in training (BC, DAgger, PPO) and evaluation alike:

* ``train.precision``: ``fp32``; ``bf16`` or ``fp16`` autocast (mixed precision: the
  parameters, the optimizer state and the loss stay fp32, the convolutions and matrix
  products run in the lower precision; fp16 also scales the loss, CUDA only); ``auto``
  picks bf16 where the hardware computes it natively (a CUDA GPU that supports it, a CPU
  with AVX512-BF16 or AMX) and fp32 elsewhere. bf16 on a CPU without it is emulated and
  much slower (docs/performance.md has the measurements).
* ``train.channels_last``: convolution weights (and so activations) in NHWC memory order.
* ``train.compile``: the fusion block (the convolutional trunk, where the time goes)
  compiled by ``torch.compile`` in place (``nn.Module.compile``: the parameter names and
  so the checkpoints are unchanged). Its first calls take a minute or more on a CPU.

Each changes the floating-point results, so each is part of a run's identity (another
value is another run). The defaults are fp32, no compilation, contiguous NCHW: on the
CPUs this suite is tested on they are also the fastest (``benchmark speed --only bc``).
On CUDA, :func:`resolve` also turns on ``cudnn.benchmark``.
"""

from __future__ import annotations

import contextlib
import functools
from dataclasses import dataclass
from pathlib import Path

import torch

from benchmark.core.config import PRECISIONS
from benchmark.core.errors import UnknownNameError, UsageError

_DTYPES = {"bf16": torch.bfloat16, "fp16": torch.float16}


@functools.cache
def cpu_has_bf16() -> bool:
    """Whether this CPU computes bf16 natively (AVX512-BF16 or AMX-BF16 in its flags)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    flags = set()
    for line in text.splitlines():
        if line.startswith("flags"):
            flags.update(line.split(":", 1)[1].split())
            break
    return bool(flags & {"avx512_bf16", "amx_bf16"})


def native_precision(device: torch.device) -> str:
    """What ``auto`` resolves to on ``device``: bf16 where it is native, else fp32."""
    if device.type == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    return "bf16" if device.type == "cpu" and cpu_has_bf16() else "fp32"


@dataclass(frozen=True)
class Compute:
    """A resolved compute setting: ``precision`` is fp32, bf16 or fp16 (never auto)."""

    device: torch.device
    precision: str = "fp32"
    channels_last: bool = False
    compile: bool = False

    @property
    def mixed(self) -> bool:
        return self.precision != "fp32"

    def autocast(self) -> contextlib.AbstractContextManager:
        """The block's autocast (a no-op at fp32)."""
        if not self.mixed:
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=_DTYPES[self.precision])

    def prepare(self, policy: torch.nn.Module) -> torch.nn.Module:
        """``policy`` (in place) in this setting's memory layout, its fusion compiled."""
        if self.channels_last:
            policy.to(memory_format=torch.channels_last)
        if self.compile and not getattr(policy, "_fgbench_compiled", False):
            policy.fusion.compile()
            policy._fgbench_compiled = True
        return policy

    def scaler(self) -> torch.amp.GradScaler:
        """The loss scaler of a training loop (active for fp16 only)."""
        return torch.amp.GradScaler(self.device.type, enabled=self.precision == "fp16")

    def describe(self) -> dict[str, object]:
        """What a record says of it (``summary.json``'s ``compute``)."""
        return {
            "device": str(self.device),
            "precision": self.precision,
            "channels_last": self.channels_last,
            "compile": self.compile,
        }

    @property
    def label(self) -> str:
        """``fp32``, ``bf16+channels-last+compile``, ...: a speed report row's mode."""
        parts = [self.precision]
        parts += ["channels-last"] if self.channels_last else []
        parts += ["compile"] if self.compile else []
        return "+".join(parts)


def clipped_step(
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    loss: torch.Tensor,
    max_norm: float,
    scaler: torch.amp.GradScaler | None = None,
    before_clip=None,
) -> None:
    """Backward, ``before_clip()`` (DD-PPO's gradient averaging), gradient-norm clipping at
    ``max_norm`` and the optimizer's step; with an enabled ``scaler`` (fp16) the loss is
    scaled, the gradients unscaled before clipping, and a step with inf/nan skipped."""
    scaling = scaler is not None and scaler.is_enabled()
    (scaler.scale(loss) if scaling else loss).backward()
    if before_clip is not None:
        before_clip()
    if scaling:
        scaler.unscale_(optimizer)
    torch.nn.utils.clip_grad_norm_(model.parameters(), max_norm)
    if scaling:
        scaler.step(optimizer)
        scaler.update()
    else:
        optimizer.step()


def to_device(x: torch.Tensor, device: torch.device) -> torch.Tensor:
    """``x`` on ``device``; a CPU tensor bound for CUDA goes through pinned memory."""
    if device.type == "cuda" and x.device.type == "cpu":
        return x.pin_memory().to(device, non_blocking=True)
    return x.to(device)


def resolve(
    device: torch.device | str,
    precision: str = "fp32",
    channels_last: bool = False,
    compile: bool = False,
) -> Compute:
    """The :class:`Compute` of these settings on ``device`` (``auto`` resolved); an unknown
    precision, or fp16 off CUDA, is a one-line error."""
    device = torch.device(device)
    if precision not in PRECISIONS:
        raise UnknownNameError("precision", precision, PRECISIONS, where="in train.precision")
    if precision == "auto":
        precision = native_precision(device)
    if precision == "fp16" and device.type != "cuda":
        raise UsageError(
            f"train.precision=fp16 needs a CUDA device (this run's is {device}); on a CPU "
            "use bf16 or fp32"
        )
    if device.type == "cuda":
        torch.backends.cudnn.benchmark = True  # fixed shapes: the fastest kernels, once
    return Compute(device, precision, bool(channels_last), bool(compile))


def from_config(cfg, device: torch.device | str) -> Compute:
    """The :class:`Compute` of a run config's ``train`` section on ``device``."""
    t = cfg.train
    return resolve(device, t.precision, t.channels_last, t.compile)


def settings(cfg) -> dict[str, object]:
    """A run config's compute settings as keywords of :func:`resolve` (picklable: what an
    evaluation worker or a recorder resolves on its own device)."""
    t = cfg.train
    return {"precision": t.precision, "channels_last": t.channels_last, "compile": t.compile}
