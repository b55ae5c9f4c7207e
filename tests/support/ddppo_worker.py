"""One DD-PPO rank on the toy task; writes its final parameters for the test to compare.

Run by tests/test_ddppo.py as ``torchrun --nproc_per_node=2 tests/support/ddppo_worker.py OUT``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import torch

from benchmark.core import config as c
from benchmark.core.registry import load_builtins
from tests.support.toy_tasks import register_toy


def main(out: Path) -> None:
    from baselines.trainers import ppo
    from baselines.trainers.distributed import init_from_env

    load_builtins()
    register_toy()
    os.environ["FGBENCH_SYNC_VECTOR"] = "1"
    cfg = c.apply_overrides(
        c.RunConfig(task="toy", agent="ef", trainer="ddppo", profile="smoke"),
        {
            "env.resolution": 64,
            "env.max_episode_steps": 8,
            "ppo.num_envs": 2,
            "ppo.num_steps": 8,
            "ppo.num_mini_batch": 2,
            "train.total_steps": 64,
            "device": "cpu",
        },
    )
    ctx = init_from_env()
    policy = ppo.train_policy(cfg, None, progress=False, dist_ctx=ctx)
    state = {k: v.detach().cpu() for k, v in policy.state_dict().items()}
    torch.save(state, out / f"rank{ctx.rank}.pt")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
