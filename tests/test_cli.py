"""The command line: listing, and every user error as one line with exit code 2."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from benchmark import cli as cli_mod
from benchmark.core import graphics
from benchmark.core.registry import AGENTS, PROFILES, TASKS, TRAINERS, load_builtins


def assert_one_line_error(code, out, err, *needles):
    assert code == 2, (code, out, err)
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ")
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_list_prints_every_registered_name(cli):
    code, out, _ = cli("list", "--no-params")
    assert code == 0
    load_builtins()
    for name in [*TASKS.names(), *TRAINERS.names(), *PROFILES.names()]:
        assert f"  {name} " in out
    for agent in AGENTS:
        for variant in agent.variants:
            label = agent.name if variant == "default" else f"{agent.name}:{variant}"
            assert f"  {label} " in out


def test_unknown_task_as_a_subprocess(results_dir):
    # The exact command of the issue, as a user would type it.
    proc = subprocess.run(
        [sys.executable, "-m", "benchmark", "run", "--task", "nope", "--agent", "ef"],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    assert_one_line_error(proc.returncode, proc.stdout, proc.stderr, "'nope'", "imagenav")
    load_builtins()
    valid = ", ".join(sorted(t.name for t in TASKS if not t.name.startswith("toy")))
    assert proc.stderr.strip() == f"error: unknown task 'nope'; valid tasks: {valid}"


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["--task", "imagenav", "--agent", "eff"], ["unknown agent 'eff'", "did you mean 'ef'"]),
        (["--task", "imagenav", "--agent", "mf:deep"], ["variant 'deep'", "depth2"]),
        (["--task", "imagenav", "--agent", "ef", "--profile", "huge"], ["'huge'", "smoke"]),
        (["--task", "imagenav", "--agent", "ef", "--trainer", "sgd"], ["trainer 'sgd'", "ppo"]),
        (["--task", "imagenav", "--agent", "ef", "--set", "ppo.lrr=1"], ["'ppo.lrr'", "ppo.lr"]),
        (["--task", "imagenav", "--agent", "ef", "--set", "ppo.lr=abc"], ["'abc'", "float"]),
        (["--task", "imagenav", "--agent", "ef", "--set", "ppo.lr"], ["key=value"]),
        (
            ["--task", "imagenav", "--agent", "ef", "--set", "env.train_difficulties=easy,hrad"],
            ["unknown bin 'hrad'", "did you mean 'hard'"],
        ),
        (["--task", "imagenav", "--agent", "oracle", "--trainer", "ppo"], ["not trained"]),
        (["--task", "imagenav", "--agent", "ef", "--bogus"], ["--bogus"]),
        (["--task", "imagenav"], ["--agent"]),
    ],
)
def test_run_bad_input_is_one_line_exit_2(cli, results_dir, args, needles):
    code, out, err = cli("run", *args)
    assert_one_line_error(code, out, err, *needles)
    assert list((results_dir / "runs").iterdir()) == []  # nothing was created


def test_unknown_subcommand(cli):
    code, out, err = cli("frobnicate")
    assert_one_line_error(code, out, err, "frobnicate")


def test_tables_unknown_profile(cli):
    assert_one_line_error(*cli("tables", "--profile", "nope"), "'nope'", "mini")


def test_missing_egl_names_setup_script(cli, results_dir, monkeypatch):
    monkeypatch.setenv("FGBENCH_LIBEGL", "libEGL-does-not-exist.so.1")
    graphics.require_egl.cache_clear()
    try:
        code, out, err = cli("run", "--task", "imagenav", "--agent", "oracle", "--profile", "smoke")
    finally:
        graphics.require_egl.cache_clear()
    assert_one_line_error(code, out, err, "EGL", "scripts/setup-system.sh")
    assert list((results_dir / "runs").iterdir()) == []


def test_a_second_sigterm_does_not_interrupt_the_first_ones_cleanup():
    previous = signal.signal(signal.SIGTERM, cli_mod._terminated)
    try:
        with pytest.raises(SystemExit) as first:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises before this ends
        assert first.value.code == 128 + signal.SIGTERM
        os.kill(os.getpid(), signal.SIGTERM)  # during the cleanup: absorbed, no second raise
        time.sleep(0.1)
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_config_prints_the_resolved_config_and_creates_nothing(cli, results_dir):
    import json

    from benchmark.core import config as config_mod
    from benchmark.core.identity import run_id

    code, out, err = cli("config", "--task", "imagenav", "--agent", "ef", "--profile", "mini")
    assert code == 0, err
    body, last = out.rsplit("\n# run id ", 1)
    data = json.loads(body)
    cfg = config_mod.from_dict(data)
    assert cfg.env.resolution == 64 and cfg.trainer == "dagger"  # the mini profile's
    assert last.startswith(f"{run_id(cfg)}; overrides: none")
    code, out, _ = cli(
        "config", "--task", "imagenav", "--agent", "ef", "--flat", "--set", "ppo.lr=1e-3"
    )
    assert code == 0 and "ppo.lr = 0.001" in out.splitlines() and "__set-" in out
    assert not (results_dir / "runs").exists() or not any((results_dir / "runs").iterdir())
    code, _, err = cli("config", "--task", "imagenav", "--agent", "nope")
    assert code == 2 and "unknown agent 'nope'" in err


def test_ddppo_without_torchrun_is_refused_before_a_run_directory(cli, results_dir, monkeypatch):
    monkeypatch.delenv("RANK", raising=False)
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    args = ("run", "--task", "imagenav", "--agent", "ef", "--trainer", "ddppo", "--profile")
    code, _, err = cli(*args, "smoke")
    assert code == 2 and "needs torchrun" in err and len(err.strip().splitlines()) == 1
    assert not (results_dir / "runs").exists() or not any((results_dir / "runs").iterdir())
    code, out, _ = cli(*args, "smoke", "--dry-run")  # the plan is still printed
    assert code == 0 and "imagenav__ef__ddppo__smoke__seed0" in out
