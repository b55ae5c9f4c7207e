"""The sweep behind the tables: its plan, what is recorded, estimates, failures."""

from __future__ import annotations

import json

from benchmark import sweep
from benchmark.table_defs import CAMERA_PERTURBED, FUSION, TABLES
from tests.test_tables import fake_run


def test_plan_has_every_seed_runs_first_and_knows_what_is_recorded(results_dir):
    fake_run("ef", [1.0, 0.0])  # imagenav__ef__dagger__mini__seed0, wall 0.1 s
    steps = sweep.plan((FUSION, CAMERA_PERTURBED), "mini", seeds=(0, 2))
    cmds = [s.command() for s in steps]
    assert len(cmds) == len(set(cmds))
    kinds = [s.argv[0] for s in steps]
    assert kinds == sorted(kinds, key=lambda k: k == "eval")  # every run before any eval
    ef = [s for s in steps if s.argv[:5] == ("run", "--task", "imagenav", "--agent", "ef")]
    assert [s.recorded for s in ef] == [True, False] and ef[1].argv[-2:] == ("--seed", "2")
    evals = [s for s in steps if s.argv[0] == "eval" and "imagenav__ef__" in s.argv[2]]
    assert [s.argv[2] for s in evals] == ["imagenav__ef__dagger__mini__seed0",
                                          "imagenav__ef__dagger__mini__seed2"]  # fmt: skip
    assert all(s.record.parent.name == "evals" for s in evals)
    seconds, unknown = sweep.estimate(steps)
    # the other imagenav runs borrow the recorded run's 0.1 s; evaluations were never timed
    assert seconds > 0 and unknown == len([s for s in steps if s.argv[0] == "eval"])
    text = sweep.describe(steps)
    assert text.startswith(f"sweep: {len(steps)} steps") and "1 recorded" in text


def test_a_failed_step_is_reported_and_the_sweep_goes_on(results_dir, monkeypatch):
    steps = sweep.plan((FUSION,), "mini")
    calls = []

    def call(argv):
        calls.append(argv)
        return 3 if len(calls) == 1 else 0

    monkeypatch.setattr(sweep.subprocess, "call", call)
    lines = []
    assert sweep.run(steps, "--skip-recorded", echo=lines.append) == 1
    assert len(calls) == len(steps) and all(c[-1] == "--skip-recorded" for c in calls)
    assert any("failed (exit 3)" in line and "going on" in line for line in lines)
    assert lines[-1].startswith("failed (exit 3): python -m benchmark run")


def test_the_command_prints_the_plan_and_checks_its_arguments(cli, results_dir):
    code, out, _ = cli("sweep", "--profile", "mini", "--dry-run", "--seeds", "0,1")
    steps = sweep.plan(TABLES, "mini", seeds=(0, 1))
    assert code == 0 and out.startswith(f"sweep: {len(steps)} steps")
    assert not any((results_dir / "runs").iterdir())  # a dry run writes nothing
    for bad, message in ((("--only", "nope"), "unknown table 'nope'"),
                         (("--seeds", "-1"), "expected seeds >= 0"),
                         (("--profile", "nope"), "unknown profile 'nope'")):  # fmt: skip
        code, _, err = cli("sweep", "--dry-run", *bad)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_recorded_wall_times_give_the_estimate(results_dir):
    fake_run("ef", [1.0])
    summary = results_dir / "runs" / "imagenav__ef__dagger__mini__seed0" / "summary.json"
    data = json.loads(summary.read_text())
    summary.write_text(json.dumps({**data, "wall_seconds": 600.0}))
    steps = [s for s in sweep.plan((FUSION,), "mini", seeds=(0, 1)) if "ef" in s.argv]
    assert sweep.estimate(steps) == (600.0, 0)  # seed 1 takes what seed 0 took
