"""The registry is strict: duplicates raise, unknown names list the valid ones."""

from __future__ import annotations

import pytest

from benchmark.core.errors import DuplicateNameError, NotAvailableError, UnknownNameError
from benchmark.core.registry import (
    AGENTS,
    PROFILES,
    TASKS,
    TRAINERS,
    AgentSpec,
    Registry,
    TaskSpec,
    TrainerSpec,
    load_builtins,
    resolve_agent,
)


@pytest.fixture
def reg():
    r = Registry("widget")
    r.register(TrainerSpec("alpha", "math:sqrt", "first"))
    r.register(TrainerSpec("beta", "math:floor", "second"))
    return r


def test_duplicate_raises(reg):
    with pytest.raises(DuplicateNameError, match="widget 'alpha' is already registered"):
        reg.register(TrainerSpec("alpha", "math:ceil", "again"))
    assert reg.get("alpha").entry_point == "math:sqrt"  # the first one survives


def test_unknown_lists_valid_names(reg):
    with pytest.raises(UnknownNameError) as info:
        reg.get("gamma")
    message = str(info.value)
    assert message == "unknown widget 'gamma'; valid widgets: alpha, beta"
    assert info.value.valid == ["alpha", "beta"]


def test_unknown_suggests_close_match(reg):
    with pytest.raises(UnknownNameError, match="did you mean 'alpha'"):
        reg.get("alpah")


def test_listing_keeps_registration_order(reg):
    assert reg.names() == ["alpha", "beta"]
    assert [s.name for s in reg] == ["alpha", "beta"]
    assert len(reg) == 2 and "beta" in reg and "gamma" not in reg


def test_load_resolves_entry_point(reg):
    assert reg.load("alpha")(9.0) == 3.0


def test_load_missing_module_is_not_available():
    r = Registry("trainer")
    r.register(TrainerSpec("ghost", "benchmark.no_such_module:train", "missing"))
    assert not r.available("ghost")
    with pytest.raises(NotAvailableError, match="trainer 'ghost' is registered but not impl"):
        r.load("ghost")


def test_spec_validation():
    with pytest.raises(ValueError, match="renderer"):
        TaskSpec("t", "m:a", "d", renderer="opengl", env_config="m:C")
    with pytest.raises(ValueError, match="env_config must name its env section"):
        TaskSpec("t", "m:a", "d")
    with pytest.raises(ValueError, match="default"):
        AgentSpec("a", "m:a", "d", variants={"x": "y"})
    with pytest.raises(ValueError, match="':'"):
        AgentSpec("a:b", "m:a", "d")


def test_builtins_register_everything_once():
    load_builtins()
    load_builtins()  # idempotent: a second call must not raise DuplicateNameError
    assert {"imagenav", "imagenav-pano", "imagenav-perturbed"} <= set(TASKS.names())
    assert {"random", "blind", "oracle", "baseline", "tied", "ef", "mf", "sf"} <= set(
        AGENTS.names()
    )
    assert {"ppo", "ddppo", "bc", "dagger"} <= set(TRAINERS.names())
    assert PROFILES.names() == ["paper", "paper-ablation", "mini", "smoke"]
    for task in TASKS:
        # a test module's toy task (tests/support/toy_tasks.py)
        if task.entry_point.startswith("tests."):
            continue
        assert task.gym_id and task.gym_id.startswith("fgbench/")


def test_gym_ids_registered_with_gymnasium():
    import gymnasium

    load_builtins()
    for task in TASKS:
        assert gymnasium.registry[task.gym_id].entry_point == task.entry_point


def test_resolve_agent_variants():
    load_builtins()
    spec, variant = resolve_agent("ef:edge")
    assert (spec.name, variant) == ("ef", "edge")
    assert resolve_agent("mf")[1] == "default"
    with pytest.raises(UnknownNameError, match="unknown variant 'bogus' of agent 'mf'"):
        resolve_agent("mf:bogus")
    with pytest.raises(UnknownNameError, match="unknown agent 'zz'"):
        resolve_agent("zz:edge")
