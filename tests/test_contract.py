"""The task contract (tasks/contract.py) and the per-task env sections (tasks/configs.py)."""

from __future__ import annotations

import json
from types import MappingProxyType

import pytest

from benchmark.core import config as c
from benchmark.core.config import check_profile
from benchmark.core.errors import UnknownNameError
from benchmark.core.registry import (
    PROFILES,
    TASKS,
    ProfileSpec,
    load_builtins,
    load_entry_point,
)
from tasks import contract


@pytest.mark.parametrize("task", ["imagenav", "imagenav-pano", "imagenav-perturbed", "rearrange"])
def test_every_task_implements_the_contract(task):
    load_builtins()
    cls = load_entry_point(TASKS.get(task).entry_point)
    assert contract.problems(cls) == []
    assert contract.summary_metrics(cls)[0] == "success"
    cols = contract.columns(cls)
    assert cols[: len(contract.ROW_IDENTITY)] == list(contract.ROW_IDENTITY) and cols[-1] == "seed"
    assert len(set(cols)) == len(cols)


#: Constructor arguments named otherwise than their field: an env built without a step cap
#: is an evaluation env (training passes ``env.max_episode_steps``).
_ARGUMENT_FIELDS = {
    "max_episode_steps": "eval_max_episode_steps",
    "episodes_per_scene": "train_episodes_per_scene",
    "goal_min_wall": "train_goal_min_wall",
}
#: Arguments whose default is deliberately not the field's, and why.
_OWN_DEFAULTS = {
    "scene_repeat_episodes": "an env built without it evaluates: each episode on its own",
}


def test_env_constructors_take_their_defaults_from_their_config_section():
    """One home per default: every constructor argument of a task's env class (and of the
    classes it builds on) that is a field of the task's ``env`` section defaults to that
    field's default."""
    import inspect

    load_builtins()
    checked = 0
    builtins = [n for n in TASKS.names() if not TASKS.get(n).entry_point.startswith("tests.")]
    for name in builtins:  # not the toy tasks other tests register
        section = c.env_config_class(name)()
        for cls in load_entry_point(TASKS.get(name).entry_point).__mro__:
            if "__init__" not in vars(cls):
                continue
            for arg, param in inspect.signature(vars(cls)["__init__"]).parameters.items():
                field = _ARGUMENT_FIELDS.get(arg, arg)
                if arg in _OWN_DEFAULTS and hasattr(section, f"train_{arg}"):
                    continue
                if param.default is inspect.Parameter.empty or not hasattr(section, field):
                    continue
                assert param.default == getattr(section, field), (name, cls.__name__, arg)
                checked += 1
    assert checked >= 2 * len(builtins)  # resolution and a step or decision cap each


def test_problems_names_what_is_missing():
    class Half:
        METRICS = (contract.Metric("spl", "rate", summary=True),)

    found = contract.problems(Half)
    assert "no config_kwargs" in found and "no summary metric 'success'" in found
    assert any("no expert" in p for p in found)
    with pytest.raises(ValueError, match="kind must be one of"):
        contract.Metric("x", "percent")


def test_each_task_has_its_own_env_section():
    load_builtins()
    nav, rearrange = (
        c.RunConfig(task="imagenav", agent="ef"),
        c.RunConfig(task="rearrange", agent="ef"),
    )
    assert type(nav.env).__name__ == "NavEnvConfig" and nav.env.train_step_cap == 1000
    assert type(rearrange.env).__name__ == "RearrangeEnvConfig"
    assert rearrange.env.train_step_cap == 12 and rearrange.env.train_dataset == "tabletop"
    assert c.apply_overrides(rearrange, {"env.max_decisions": "9"}).env.max_decisions == 9
    with pytest.raises(UnknownNameError, match=r"'env\.max_episode_steps' for task 'rearrange'"):
        c.apply_overrides(rearrange, {"env.max_episode_steps": "40"})
    with pytest.raises(UnknownNameError, match=r"'env\.max_decisions' for task 'imagenav'"):
        c.apply_overrides(nav, {"env.max_decisions": "9"})
    assert "env.max_decisions" not in c.settable_keys(nav)


def test_a_record_from_the_shared_env_section_still_loads():
    """Runs recorded before per-task sections store navigation's env keys for every task."""
    load_builtins()
    data = c.to_dict(c.RunConfig(task="rearrange", agent="ef"))
    data["env"].update(max_episode_steps=200, train_dataset="houses", train_difficulties=[])
    assert c.from_dict(json.loads(json.dumps(data))) == c.RunConfig(task="rearrange", agent="ef")
    data["env"]["max_decisoins"] = 3  # not a legacy key: still an error
    with pytest.raises(UnknownNameError, match="max_decisoins"):
        c.from_dict(data)


def test_profiles_are_checked_against_every_task_they_reach():
    load_builtins()
    for profile in PROFILES:
        check_profile(profile)  # the built-in ones are valid
    bad = ProfileSpec(
        "bad", "nav key for every task", overrides=MappingProxyType({"env.max_episode_steps": 40})
    )
    with pytest.raises(ValueError, match=r"profile 'bad', task 'rearrange'.*max_episode_steps"):
        PROFILES.register(bad)
    assert "bad" not in PROFILES
    typo = ProfileSpec("typo", "", env_overrides=MappingProxyType({"NavConfig": {}}))
    with pytest.raises(ValueError, match="unknown env sections: \\['NavConfig'\\]"):
        check_profile(typo)
    mini = PROFILES.get("mini")
    assert mini.resolved("imagenav")["env.train_dataset"] == "rooms"
    assert "env.train_dataset" not in mini.resolved("rearrange")
