"""Generated ``--set`` values for every key (Hypothesis): wrong types, NaN and infinities,
extremes, empty strings, unicode and control characters, lists with repeats and typos.

Each one goes through the real command line (``benchmark run ... --dry-run``, which runs
every check that a run does before it creates anything) and must end in one of two ways:

- exit 2 with exactly one line on stderr, ``error: ...``, naming the key, and no traceback;
- exit 0, and the resolved config is standard JSON (no NaN or infinity) that reads back
  as the same config (so the run can be resumed), with a device that exists, an image
  side the agent's encoders take, and no list that repeats an item.

In both cases nothing is created under ``results/``. The default suite draws a bounded
number of examples per task; ``nox -s fuzz`` (``FGBENCH_FUZZ_EXAMPLES``) draws many more.
"""

from __future__ import annotations

import contextlib
import io
import json
import typing

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from benchmark import cli
from benchmark.core import config as c
from benchmark.core.registry import TASKS, load_builtins
from tests.support.workspace import fuzz_examples

load_builtins()
#: (task, agent): a learned agent (the cross-field rules) and a reference agent.
RUNS = (("imagenav", "ef"), ("rearrange", "ef"), ("instance-imagenav", "oracle"))
NAMES = [
    "easy",
    "medium",
    "hard",
    "hrad",
    "rooms/val",
    "houses/val",
    "houses/test",
    "shuffled-goal",
    "shuffled",
    "gru",
    "none",
    "lstm",
    "cosine",
    "inv_sqrt",
    "cpu",
    "cuda",
    "cuda:0",
    "auto",
    "rooms",
    "houses",
    "",
    " ",
    "é",
    "\x00",
    "a,b",
]


def _keys(task: str) -> dict[str, typing.Any]:
    return c.settable_keys(c.RunConfig(task=task, agent="ef"))


def values(hint: typing.Any) -> st.SearchStrategy[str]:
    """Raw ``--set`` values aimed at a field of type ``hint``, and at its neighbours."""
    junk = st.one_of(st.text(max_size=8), st.sampled_from(NAMES))
    floats = st.floats(allow_nan=True, allow_infinity=True).map(repr)
    words = st.sampled_from(
        [
            "nan",
            "NaN",
            "inf",
            "-inf",
            "1e400",
            "-1e400",
            "1e-400",
            "-0.0",
            "0",
            "1",
            "-1",
            "1.5",
            "1e3",
            "1_000",
            "9" * 40,
            "0x10",
        ]
    )
    ints = st.integers(min_value=-(2**70), max_value=2**70).map(str)
    if hint is float:
        return st.one_of(floats, words, ints, junk)
    if hint is int:
        return st.one_of(ints, words, floats, junk)
    if hint is bool:
        return st.one_of(st.sampled_from(["true", "false", "yes", "0", "maybe", "TRUE", "2"]), junk)
    if typing.get_origin(hint) is tuple:
        items = st.lists(st.sampled_from(NAMES), max_size=4)
        return st.one_of(items.map(",".join), junk)
    return junk


@st.composite
def settings_of(draw, task: str) -> tuple[str, str]:
    keys = _keys(task)
    key = draw(st.sampled_from(sorted(keys)))
    return key, draw(values(keys[key]))


def _dry_run(task: str, agent: str, key: str, raw: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    argv = [
        "run",
        "--task",
        task,
        "--agent",
        agent,
        "--profile",
        "smoke",
        "--set",
        f"{key}={raw}",
        "--dry-run",
    ]
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


def _check_accepted(task: str, agent: str, key: str, raw: str) -> None:
    import argparse

    from benchmark.core.registry import resolve_agent
    from benchmark.validation import resolve_config

    args = argparse.Namespace(
        task=task,
        agent=agent,
        trainer=None,
        profile="smoke",
        seed=0,
        overrides=[f"{key}={raw}"],
        resume=False,
        overwrite=False,
        skip_recorded=False,
    )
    cfg = resolve_config(args)
    text = json.dumps(c.to_dict(cfg), allow_nan=False)  # standard JSON: no NaN, no inf
    assert c.from_dict(json.loads(text)) == cfg  # reads back as the same run (resumable)
    if resolve_agent(cfg.agent)[0].trainable:
        assert cfg.env.resolution % 32 == 0
    assert cfg.device in ("auto", "cpu") or cfg.device.startswith("cuda")
    for k, hint in c.settable_keys(cfg).items():
        if typing.get_origin(hint) is tuple:
            value = _value(cfg, k)
            assert len(set(value)) == len(value), (k, value)


def _value(cfg: c.RunConfig, key: str) -> typing.Any:
    obj: typing.Any = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


@pytest.mark.parametrize(("task", "agent"), RUNS)
def test_generated_settings_are_one_line_or_a_sound_config(task, agent, results_dir):
    from benchmark.core import graphics

    # every accepted setting then reaches the renderer check: it must pass (the suite's
    # set-up installs EGL and Vulkan; without them this fails here, naming what is missing)
    graphics.require(TASKS.get(task).renderer)

    @settings(
        max_examples=fuzz_examples(40),
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture],
    )
    @given(setting=settings_of(task))
    def check(setting):
        key, raw = setting
        code, out, err = _dry_run(task, agent, key, raw)
        lines = [line for line in err.splitlines() if line.strip()]
        assert "Traceback" not in err, err
        assert code in (0, 2), (code, err)
        if code == 2:
            assert len(lines) == 1 and lines[0].startswith("error: "), err
            assert key in lines[0] or key.rsplit(".", 1)[-1] in lines[0], (key, lines[0])
        else:
            assert lines == [] and out.startswith("run "), (out, err)
            _check_accepted(task, agent, key, raw)
        assert not (results_dir / "runs").exists() or not any((results_dir / "runs").iterdir())

    check()
