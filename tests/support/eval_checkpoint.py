"""``python -m tests.support.eval_checkpoint RUN_DIR WORKERS OUT_DIR``: evaluate a recorded run's
checkpoint again, in this fresh process, with ``eval.workers=WORKERS``, and write the
record's ``episodes.parquet`` to ``OUT_DIR`` by the runner's own code path (the same
evaluation and controls as ``benchmark run``; the toy task is registered too)."""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path


def main(run_dir: str, workers: str, out_dir: str) -> int:
    from baselines.policy_agent import decoding, load_agent
    from benchmark import evaluation
    from benchmark.core import config as c
    from benchmark.core.registry import TASKS, load_builtins
    from benchmark.core.runs import Run
    from tests.support.toy_tasks import register_toy

    load_builtins()
    register_toy()
    cfg = c.from_dict(json.loads((Path(run_dir) / "config.json").read_text()))
    cfg.eval.workers = int(workers)
    task = TASKS.get(cfg.task)
    make_agent = functools.partial(
        load_agent, str(Path(run_dir) / "checkpoint.pt"), seed=cfg.seed, **decoding(cfg)
    )
    controls = cfg.eval.controls
    episodes = evaluation.evaluate_with_controls(
        cfg, task, make_agent, controls=controls, progress=False
    )
    Run(Path(out_dir), cfg).write_episodes(episodes)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
