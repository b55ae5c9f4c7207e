"""How a sweep step runs as a cluster job (``benchmark sweep --launcher slurm``).

A step is ``python -m benchmark ARGV`` in a child process. A DD-PPO run is one SLURM job
of ``nodes x gpus`` tasks, one rank per GPU: SLURM's ``srun`` (which submitit's sbatch
script uses) starts every task, and each task exports torch.distributed's ``env://``
rendezvous variables (``MASTER_ADDR`` = the first node, ``MASTER_PORT`` from the job id,
``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``: ``submitit.helpers.TorchDistributedEnvironment``)
before it starts its rank, as torchrun would (``baselines/trainers/distributed.py`` reads
them). A job that reaches its time limit or is preempted is requeued by submitit
(:class:`Job` is ``Checkpointable``: the same step again), and the step's
``--skip-recorded`` resumes the run from its last checkpoint; rank 0 alone writes it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass

import submitit


@dataclass(frozen=True)
class Slurm:
    """A sweep's job parameters (``benchmark sweep --launcher slurm`` options)."""

    partition: str | None = None
    account: str | None = None
    nodes: int = 1
    """Nodes per DD-PPO run (other steps use one)."""
    gpus: int = 1
    """GPUs per node; a DD-PPO run starts one rank per GPU (the paper: 8 x RTX 3090)."""
    cpus: int = 8
    """CPUs per task (one rank's simulators)."""
    timeout_min: int = 720
    """Per job; on reaching it the job is checkpointed and requeued."""

    def parameters(self, distributed: bool) -> dict:
        """submitit's executor parameters for a DD-PPO run or another step."""
        ranks_per_node = max(1, self.gpus) if distributed else 1
        out = {
            "timeout_min": self.timeout_min,
            "nodes": self.nodes if distributed else 1,
            "tasks_per_node": ranks_per_node,
            "gpus_per_node": self.gpus if distributed else min(self.gpus, 1),
            "cpus_per_task": self.cpus,
            "name": "fgbench-ddppo" if distributed else "fgbench-sweep",
        }
        if self.partition:
            out["slurm_partition"] = self.partition
        if self.account:
            out["slurm_account"] = self.account
        return out


class Job(submitit.helpers.Checkpointable):
    """One step as a (multi-task) job: ``python -m benchmark ARGV``; with ``distributed``
    each task is a DD-PPO rank. Requeued as it is on timeout or preemption."""

    def __init__(self, distributed: bool = False):
        self.distributed = distributed

    def __call__(self, argv: list[str]) -> int:
        env = dict(os.environ)
        if self.distributed:
            dist = submitit.helpers.TorchDistributedEnvironment()
            env.update(
                MASTER_ADDR=dist.master_addr,
                MASTER_PORT=str(dist.master_port),
                RANK=str(dist.rank),
                WORLD_SIZE=str(dist.world_size),
                LOCAL_RANK=str(dist.local_rank),
                LOCAL_WORLD_SIZE=str(dist.local_world_size),
            )
        # The step dies with its task: cancelled, preempted or timed out, the task ends and
        # its step gets SIGTERM (a clean stop: its lock released, its checkpoint kept), never
        # an orphan that writes the run on while the requeued job resumes it.
        return subprocess.call(
            [sys.executable, "-m", "benchmark", *argv], env=env, preexec_fn=_die_with_parent
        )


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the parent dies (Linux ``prctl``)."""
    import ctypes
    import signal

    if sys.platform.startswith("linux"):
        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def torchrun(argv: list[str], ranks: int) -> list[str]:
    """The local command of a DD-PPO step: ``ranks`` processes under torchrun on this
    machine (a free rendezvous port: ``--standalone``)."""
    return [
        sys.executable, "-m", "torch.distributed.run", "--standalone",
        f"--nproc_per_node={ranks}", "-m", "benchmark", *argv,
    ]  # fmt: skip
