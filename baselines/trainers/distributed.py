"""torch.distributed plumbing for DD-PPO (Wijmans et al. 2020), launched by ``torchrun``.

Each process steps its own environments and computes its own PPO gradients; gradients
are averaged with one all-reduce per mini-batch, so parameters stay identical across
ranks (they start identical: rank 0's initial weights are broadcast). DD-PPO's
preemption: once ``sync_frac`` of the workers have finished their rollout, the others
cut theirs short (but not before a quarter of it), so one slow simulator cannot stall
every GPU. Backend: NCCL when CUDA is present, gloo on CPU.
"""

from __future__ import annotations

import datetime
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from benchmark.core.errors import UsageError

#: habitat-baselines DD-PPO: a preempted rollout still collects >= 25% of num_steps.
SHORT_ROLLOUT_THRESHOLD = 0.25


@dataclass
class DistContext:
    rank: int
    world_size: int
    local_rank: int
    backend: str
    store: dist.Store

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def launched_by_torchrun() -> bool:
    return "RANK" in os.environ and "WORLD_SIZE" in os.environ


def require_torchrun() -> None:
    """One line and exit code 2 unless torchrun started this process (DD-PPO's ranks)."""
    if not launched_by_torchrun():
        raise UsageError(
            "trainer 'ddppo' needs torchrun: torchrun --nproc_per_node=N -m benchmark run ... "
            "--trainer ddppo (or use --trainer ppo for one process)"
        )


def init_from_env() -> DistContext:
    """Initialise the default process group from torchrun's environment variables."""
    if not launched_by_torchrun():
        raise RuntimeError("DD-PPO must be launched with torchrun (RANK/WORLD_SIZE unset)")
    rank, world = int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
    local_rank = int(os.environ.get("LOCAL_RANK", 0))
    backend = "nccl" if torch.cuda.is_available() else "gloo"
    if backend == "nccl":
        torch.cuda.set_device(local_rank)
    if not dist.is_initialized():
        dist.init_process_group(backend, timeout=datetime.timedelta(minutes=30))
    # A second store for the preemption counters, next to torchrun's rendezvous port
    # (habitat-baselines does the same).
    store = dist.TCPStore(
        os.environ["MASTER_ADDR"],
        int(os.environ["MASTER_PORT"]) + 1,
        world,
        rank == 0,
        timeout=datetime.timedelta(minutes=30),
    )
    return DistContext(rank, world, local_rank, backend, store)


def broadcast_parameters(module: torch.nn.Module, src: int = 0) -> None:
    for tensor in [*module.parameters(), *module.buffers()]:
        dist.broadcast(tensor.data, src)


def broadcast_object(obj, rank: int, src: int = 0):
    """Rank ``src``'s ``obj`` (any picklable value) on every rank."""
    box = [obj if rank == src else None]
    dist.broadcast_object_list(box, src)
    return box[0]


def average_gradients(module: torch.nn.Module, world_size: int) -> None:
    """All-reduce the gradients of ``module`` into their mean (one flat buffer)."""
    params = [p for p in module.parameters() if p.requires_grad]
    grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= world_size
    offset = 0
    for p, g in zip(params, grads, strict=True):
        n = g.numel()
        p.grad = flat[offset : offset + n].view_as(g).clone()
        offset += n


def all_reduce_mean(values: dict[str, float], world_size: int) -> dict[str, float]:
    keys = sorted(values)
    t = torch.tensor([float(values[k]) for k in keys], dtype=torch.float64)
    dist.all_reduce(t)
    return {k: float(v) / world_size for k, v in zip(keys, t.tolist(), strict=True)}


def all_reduce_sum(value: float) -> float:
    t = torch.tensor([float(value)], dtype=torch.float64)
    dist.all_reduce(t)
    return float(t.item())


class Preemption:
    """Counts finished rollouts of one update in the store; tells stragglers to stop."""

    def __init__(self, ctx: DistContext, sync_frac: float):
        self.ctx, self.sync_frac = ctx, sync_frac

    def finished(self, update: int) -> None:
        self.ctx.store.add(f"rollout_done_{update}", 1)

    def should_stop(self, update: int, step: int, num_steps: int) -> bool:
        if step < int(SHORT_ROLLOUT_THRESHOLD * num_steps):
            return False
        done = self.ctx.store.add(f"rollout_done_{update}", 0)
        return done >= self.sync_frac * self.ctx.world_size


def sync_running_stats(module: torch.nn.Module, world_size: int) -> None:
    """Pool the observation normalisers' statistics across ranks (habitat all-reduces them).

    Every rank folds its own batches into its ``RunningMeanAndVar``; afterwards the means
    and second moments are averaged (ranks see equally many samples), so all ranks
    normalise identically again.
    """
    for sub in module.modules():
        if not all(hasattr(sub, name) for name in ("_mean", "_var", "_count")):
            continue
        mean, var = sub._mean, sub._var
        stacked = torch.stack([mean, var + mean.pow(2)])
        dist.all_reduce(stacked)
        stacked /= world_size
        mean.copy_(stacked[0])
        var.copy_((stacked[1] - stacked[0].pow(2)).clamp_min(0.0))
