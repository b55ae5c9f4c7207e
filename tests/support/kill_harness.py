"""Kill-anywhere resume (issue 14 item 5): SIGKILL a run at a point of one of its stages,
resume it, and check that it finishes with a complete, valid record whose evaluation is
the uninterrupted run's, row for row.

Runs are the toy task's (tests/support/toy_tasks.py) through ``python -m
tests.support.toy_cli``, so that a kill hits a real process with real files; a kill point
is a stage of tests/support/toy_cli.py and the how-many-th call of it (``demos:2`` = the
second recording: DAgger's first rollouts).
``tests/test_kill_resume.py`` runs a short subset by default and 20 seeded random points
(slow); ``python -m tests.support.kill_harness`` prints the table of all 20.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from benchmark.core.seeding import rng
from tests.support import workspace as W
from tests.support.workspace import TOY

#: run kind -> its command's arguments (checkpoints often, so a kill can fall between them)
_PPO_SETS = ("train.checkpoint_interval=16", "train.exact_resume=true")
KINDS = {
    "ppo": ("--agent", "ef", "--trainer", "ppo", *(a for s in _PPO_SETS for a in ("--set", s))),
    "bc": ("--agent", "ef", "--trainer", "bc", "--set", "il.epochs=2"),
    "dagger": ("--agent", "ef", "--trainer", "dagger", "--set", "il.dagger_iterations=2"),
    "eval": ("--agent", "oracle"),
}
#: run kind -> the stages it passes through, with how many calls of each it makes
STAGES = {
    "ppo": {"rollout": 2, "checkpoint": 3, "eval": 1, "record": 1},
    "bc": {"demos": 1, "fit": 1, "checkpoint": 2, "eval": 1, "record": 1},
    "dagger": {"demos": 3, "fit": 3, "checkpoint": 4, "eval": 1, "record": 1},
    "eval": {"eval": 1, "record": 1},
}
RECORD = ("config.json", "meta.json", "episodes.parquet", "summary.json")  # + a trained
# run's curve.csv and checkpoint.pt


@dataclass(frozen=True)
class Kill:
    kind: str
    stage: str
    nth: int

    @property
    def label(self) -> str:
        return f"{self.kind} at {self.stage}:{self.nth}"


def all_kills() -> list[Kill]:
    """Every kill point: each call of each stage of each kind of run."""
    return [
        Kill(kind, stage, nth)
        for kind, stages in STAGES.items()
        for stage, calls in stages.items()
        for nth in range(1, calls + 1)
    ]


def random_kills(count: int, seed: int = 0) -> list[Kill]:
    """``count`` distinct kill points (seeded): first one random call of every stage of
    every kind of run, then more drawn from the rest of :func:`all_kills`."""
    gen = rng("kill-harness", seed)
    first = [
        Kill(kind, stage, int(gen.integers(1, calls + 1)))
        for kind, stages in STAGES.items()
        for stage, calls in stages.items()
    ]
    rest = [k for k in all_kills() if k not in first]
    more = [rest[i] for i in gen.permutation(len(rest))[: max(count - len(first), 0)]]
    return sorted([*first, *more][:count], key=all_kills().index)


def argv(kind: str) -> list[str]:
    return ["run", "--task", "toy", *KINDS[kind], *TOY]


def launch(args: list[str], ws: Path, pause: str | None = None) -> subprocess.Popen:
    ws.mkdir(parents=True, exist_ok=True)
    env = W.env_for(ws, **({"FGBENCH_TEST_PAUSE": pause} if pause else {}))
    return W.launch(args, ws, env)


def run(args: list[str], ws: Path) -> None:
    code, _, err = W.finish(launch(args, ws), ws)
    if code != 0:
        raise AssertionError(f"{' '.join(args)} exited {code}: {err[-2000:]}")


def run_dir(ws: Path, kind: str) -> Path:
    trainer = "none" if kind == "eval" else KINDS[kind][3]
    (path,) = [
        p
        for p in (ws / "results" / "runs").iterdir()
        if p.name.startswith(f"toy__{KINDS[kind][1]}__{trainer}__")
    ]
    return path


def kill_and_resume(kill: Kill, ws: Path) -> dict:
    """Start the run, SIGKILL it when it reaches ``kill``, resume it; return what happened."""
    proc = launch(argv(kill.kind), ws, pause=f"{kill.stage}:{kill.nth}")
    killed = W.wait_for(proc, f"PAUSE {kill.stage}")
    if killed:
        os.killpg(proc.pid, signal.SIGKILL)  # the run and any worker it started
    W.finish(proc, ws)
    had_checkpoint = any(run_dir(ws, kill.kind).glob("checkpoint*.pt")) if killed else None
    run([*argv(kill.kind), "--skip-recorded"], ws)  # resumes an interrupted run
    return {"killed": killed, "resumed_from_checkpoint": bool(had_checkpoint)}


def check_record(path: Path) -> pd.DataFrame:
    """Every file of a finished record is there and reads; returns its episodes."""
    trained = "__none__" not in path.name
    for name in (*RECORD, *(("curve.csv", "checkpoint.pt") if trained else ())):
        assert (path / name).exists(), f"{path.name} lacks {name}"
    for name in ("config.json", "meta.json", "summary.json"):
        json.loads((path / name).read_text())
    if trained:
        assert len(pd.read_csv(path / "curve.csv")) >= 1
    episodes = pd.read_parquet(path / "episodes.parquet")
    summary = json.loads((path / "summary.json").read_text())
    assert summary["run"] == path.name and len(episodes) >= 1
    assert not list(path.glob(".*.tmp")), "a temporary file was left behind"
    return episodes


def reference(kind: str, ws: Path) -> Path:
    """The uninterrupted run of ``kind`` in ``ws``; returns its record's directory."""
    run(argv(kind), ws)
    check_record(run_dir(ws, kind))
    return run_dir(ws, kind)


def same_run(a: Path, b: Path) -> bool:
    """The same evaluation rows, and (for a trained run) the same final weights."""
    import torch

    ea, eb = (pd.read_parquet(p / "episodes.parquet") for p in (a, b))
    if not ea.equals(eb):
        return False
    if not (a / "checkpoint.pt").exists():
        return True
    wa, wb = (torch.load(p / "checkpoint.pt", weights_only=False)["policy"] for p in (a, b))
    return wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


if __name__ == "__main__":  # pragma: no cover - a report, not a test
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        refs = {k: reference(k, Path(tmp) / f"ref-{k}") for k in KINDS}
        for i, kill in enumerate(random_kills(20)):
            ws = Path(tmp) / f"kill{i}"
            what = kill_and_resume(kill, ws)
            check_record(run_dir(ws, kill.kind))
            same = same_run(refs[kill.kind], run_dir(ws, kill.kind))
            rows.append({"kill": kill.label, **what, "complete": True, "same_run": same})
            print(rows[-1], flush=True)
    print(pd.DataFrame(rows).to_markdown(index=False))
