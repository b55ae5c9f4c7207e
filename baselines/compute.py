"""How a policy's arithmetic runs: precision, memory layout, compilation (``train.*``).

Three settings of a run (``benchmark/core/config.py``, ``TrainConfig``) choose how every
learned sample is computed, in training (BC, DAgger, PPO) and evaluation alike:

* ``train.precision``: ``fp32``; ``bf16`` or ``fp16`` autocast (mixed precision: the
  parameters, the optimizer state and the loss stay fp32, the convolutions and matrix
  products run in the lower precision; fp16 also scales the loss, CUDA only); ``auto``
  picks bf16 where the hardware computes it natively (a CUDA device of compute
  capability 8.0 or more, a CPU with AVX512-BF16 or AMX) and fp32 elsewhere. bf16 on a
  CPU without it is emulated and much slower (docs/performance.md has the measurements).
* ``train.channels_last``: convolution weights (and so activations) in NHWC memory order.
* ``train.compile``: the fusion block (the convolutional trunk, where the time goes)
  compiled by ``torch.compile`` in place (``nn.Module.compile``: the parameter names and
  so the checkpoints are unchanged). Its first calls take a minute or more on a CPU.

Each changes the floating-point results, so each is part of a run's identity (another
value is another run). The defaults are fp32, no compilation, contiguous NCHW: on the
CPUs this suite is tested on they are also the fastest (``benchmark speed --only bc``).
On CUDA, :func:`resolve` also turns on ``cudnn.benchmark`` for any setting but the fp32
default (autotuned kernels differ from run to run). DAgger's CPU recorders compute as
:func:`for_recorders` says.
"""

from __future__ import annotations

import contextlib
import functools
import json
import sys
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
    """What ``auto`` resolves to on ``device``: bf16 where it is native (a CUDA device of
    compute capability 8.0 or more, Ampere on; a CPU with AVX512-BF16 or AMX), else fp32."""
    if device.type == "cuda":
        return "bf16" if torch.cuda.get_device_capability(device) >= (8, 0) else "fp32"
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
        """``policy`` (in place) in this setting's memory layout, its fusion compiled.
        Copy a policy before preparing it, not after: a deep copy of a compiled module
        would call the original's compiled forward (``nn.Module.compile`` keeps it as a
        function, which ``copy.deepcopy`` shares)."""
        if self.channels_last:
            policy.to(memory_format=torch.channels_last)
        if self.compile and getattr(policy.fusion, "_compiled_call_impl", None) is None:
            policy.fusion.compile()
        return policy

    def scaler(self) -> torch.amp.GradScaler:
        """The loss scaler of a training loop (active for fp16 only)."""
        return torch.amp.GradScaler(self.device.type, enabled=self.precision == "fp16")

    def describe(self) -> dict[str, object]:
        """What a record says of it (a run folder's ``compute.json``)."""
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
            f"--set train.precision=fp16 needs a CUDA device (this run's is {device}; fp16 "
            "autocast scales the loss on a GPU); on a CPU use bf16 or fp32"
        )
    setting = Compute(device, precision, bool(channels_last), bool(compile))
    if device.type == "cuda" and setting.label != "fp32":
        # cuDNN picks its kernels by timing them: the fastest, but not the same ones on
        # every run, so the fp32 default keeps torch's deterministic choice
        torch.backends.cudnn.benchmark = True
    return setting


def from_config(cfg, device: torch.device | str) -> Compute:
    """The :class:`Compute` of a run config's ``train`` section on ``device``."""
    return resolve(device, **settings(cfg))


def for_recorders(cfg) -> Compute:
    """How DAgger's recording processes (CPU, one thread each) compute with a run config:
    bf16 only where the CPU computes it natively and the run asks for bf16 or ``auto``,
    else fp32 (fp16 needs CUDA; emulated bf16 would be ~25x slower), and uncompiled (each
    round's recorders build a fresh policy: a compilation each would cost more than it
    saves). The rollouts' actions are sampled, so this changes no label."""
    t = cfg.train
    native = t.precision in ("bf16", "auto") and cpu_has_bf16()
    return resolve("cpu", "bf16" if native else "fp32", t.channels_last, False)


def record(run, setting: Compute) -> None:
    """Write ``setting`` as the run's ``compute.json``; on a resume whose setting resolved
    differently (``auto`` on another machine), say so on stderr first."""
    path = run.path / "compute.json"
    now = setting.describe()
    try:
        before = json.loads(path.read_text()) if path.exists() else None
    except (OSError, ValueError):
        before = None
    if isinstance(before, dict) and before != now:
        print(
            f"warning: {run.path.name} was computed as {before}, and resumes as {now}",
            file=sys.stderr,
        )
    run.write_json("compute.json", now)


def settings(cfg) -> dict[str, object]:
    """A run config's compute settings as keywords of :func:`resolve` (picklable: what an
    evaluation worker or a recorder resolves on its own device)."""
    t = cfg.train
    return {"precision": t.precision, "channels_last": t.channels_last, "compile": t.compile}
