"""DD-PPO smoke test: 2 CPU processes under torchrun (gloo) end with identical parameters."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

pytestmark = pytest.mark.e2e  # the quick tier (nox -s quick) leaves these out

WORKER = Path(__file__).parent / "support" / "ddppo_worker.py"


def test_two_ranks_keep_identical_parameters(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        "--master_port=29731",
        "--rdzv_backend=c10d",
        "--rdzv_endpoint=127.0.0.1:29731",
        str(WORKER),
        str(tmp_path),
    ]
    proc = subprocess.run(
        cmd, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    r0, r1 = (torch.load(tmp_path / f"rank{r}.pt") for r in (0, 1))
    assert r0.keys() == r1.keys()
    for key in r0:
        torch.testing.assert_close(r0[key], r1[key], rtol=0, atol=0, msg=key)
    # ...and training moved them: the observation normaliser has seen the ranks' data.
    counts = [v for k, v in r0.items() if k.endswith("_count")]
    assert counts and all(float(v) > 0 for v in counts)
