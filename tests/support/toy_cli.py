"""``python -m tests.support.toy_cli ARGS``: the suite's command line with the test-only toy task
registered, for tests that must run a command in a process of its own (signals, kills,
resource limits), as a user would.

``FGBENCH_TEST_PAUSE=STAGE[:N]`` makes the N-th call (default 1) of that stage's function
print ``PAUSE STAGE`` on stdout and sleep, so that a test can signal or kill the process at
a known point. Stages: ``demos`` (recording demonstrations or DAgger rollouts), ``fit``
(an imitation fit), ``rollout`` (a PPO rollout), ``checkpoint`` (a checkpoint write),
``eval`` (an evaluation), ``record`` (writing the run's record); ``count`` prints
``CALL STAGE`` at every call of every stage instead. Nothing of this is in the
suite itself: the functions are wrapped here, in the test process.
"""

from __future__ import annotations

import importlib
import os
import sys
import time

#: stage -> (module, function) whose call marks it
STAGES = {
    "demos": ("baselines.trainers.imitation", "record"),
    "fit": ("baselines.trainers.imitation", "fit"),
    "rollout": ("baselines.trainers.ppo", "collect_rollout"),
    "checkpoint": ("baselines.checkpoint", "save"),
    "eval": ("benchmark.evaluation", "evaluate"),
    "record": ("benchmark.reporting", "record_evaluation"),
}


def _pause_at(spec: str) -> None:
    """Wrap the stage's function; ``count`` wraps every stage and only prints each call."""
    for stage in STAGES if spec == "count" else [spec.partition(":")[0]]:
        _wrap(stage, 0 if spec == "count" else int(spec.partition(":")[2] or 1))


def _wrap(stage: str, nth: int) -> None:
    module_name, name = STAGES[stage]
    module = importlib.import_module(module_name)
    original, calls = getattr(module, name), [0]

    def paused(*args, **kwargs):
        calls[0] += 1
        if not nth:
            print(f"CALL {stage}", flush=True)
        elif calls[0] == nth:
            print(f"PAUSE {stage}", flush=True)
            time.sleep(120)
        return original(*args, **kwargs)

    setattr(module, name, paused)


def main(argv: list[str]) -> int:
    from benchmark.core.registry import load_builtins
    from tests.support.toy_tasks import register_toy

    load_builtins()
    register_toy()
    if os.environ.get("FGBENCH_TEST_PAUSE"):
        _pause_at(os.environ["FGBENCH_TEST_PAUSE"])
    from benchmark.cli import main as cli_main

    return cli_main(argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
