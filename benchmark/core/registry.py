"""A small strict registry of tasks, agents, trainers and profiles.

Modelled on gymnasium's registration (a plain dict of specs, lazy ``"module:attr"`` entry
points) without its leniency: registering a name twice raises, looking up an unknown
name raises an error listing the valid names. Tasks register themselves in
``tasks/__init__.py``, agents in ``baselines/__init__.py``, trainers in
``baselines/trainers/__init__.py`` and profiles in ``benchmark/profiles.py`` - one place
per package - and :func:`load_builtins` imports those modules.

Example:
    >>> reg = Registry("widget")
    >>> _ = reg.register(TrainerSpec("w1", "math:sqrt", "a widget"))
    >>> reg.get("w1").name
    'w1'
    >>> reg.get("w9")
    Traceback (most recent call last):
    ...
    benchmark.core.errors.UnknownNameError: unknown widget 'w9'; valid widgets: w1
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Generic, Protocol, TypeVar

from benchmark.core.errors import DuplicateNameError, NotAvailableError, UnknownNameError


def load_entry_point(entry_point: str) -> Any:
    """Import ``"package.module:attr"`` and return the attribute."""
    module_name, _, attr = entry_point.partition(":")
    if not attr:
        raise ValueError(f"entry point '{entry_point}' must look like 'module:attr'")
    module = importlib.import_module(module_name)
    return getattr(module, attr)


def entry_point_exists(entry_point: str) -> bool:
    """Whether the entry point's module can be found, without importing heavy code."""
    module_name = entry_point.partition(":")[0]
    try:
        return importlib.util.find_spec(module_name) is not None
    except ModuleNotFoundError:  # a parent package is missing
        return False


class _Spec(Protocol):
    name: str
    entry_point: str
    description: str


@dataclass(frozen=True)
class TaskSpec:
    """A task: a gymnasium environment plus what the runner needs to know about it.

    Attributes:
        name: suite name used on the command line (``imagenav``).
        entry_point: ``"module:Class"`` of the environment.
        description: one line for ``benchmark list``.
        gym_id: the gymnasium id it is also registered under (``fgbench/ImageNav-v0``).
        renderer: ``"egl"`` (MiniWorld/OpenGL) or ``"vulkan"`` (ManiSkill/SAPIEN).
        eval_splits: ``(dataset, split)`` pairs evaluated by ``benchmark run``.
        kwargs: default constructor arguments.
        env_config: ``"module:Class"`` of the task's ``env`` section of the run config
            (a subclass of ``benchmark.core.config.EnvConfig``: ``tasks/configs.py``).
        default_trainer: the trainer ``benchmark run`` uses when none is given.
    """

    name: str
    entry_point: str
    description: str
    gym_id: str | None = None
    renderer: str = "egl"
    eval_splits: tuple[tuple[str, str], ...] = ()
    kwargs: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    env_config: str = ""
    default_trainer: str = "ppo"

    def __post_init__(self) -> None:
        if ":" not in self.env_config:
            raise ValueError(
                f"task '{self.name}': env_config must name its env section "
                "('module:Class', a benchmark.core.config.EnvConfig)"
            )
        if self.renderer not in ("egl", "vulkan", "none"):
            raise ValueError(f"task '{self.name}': renderer must be egl, vulkan or none")


@dataclass(frozen=True)
class AgentSpec:
    """An agent family with named variants (``ef`` with ``ef:edge``, ``ef:stack3d``, ...).

    Attributes:
        name: family name (``ef``).
        entry_point: ``"module:callable"`` building the agent: ``build(variant, **kwargs)``.
        description: one line for ``benchmark list``.
        variants: variant name -> one-line description; ``default`` is the plain name.
        trainable: False for reference agents (random, blind, oracle) that only evaluate.
        param_counter: optional ``"module:callable"`` returning the parameter count of a
            variant, shown by ``benchmark list``.
    """

    name: str
    entry_point: str
    description: str
    variants: Mapping[str, str] = field(
        default_factory=lambda: MappingProxyType({"default": "as in the paper"})
    )
    trainable: bool = True
    param_counter: str | None = None

    def __post_init__(self) -> None:
        if "default" not in self.variants:
            raise ValueError(f"agent '{self.name}' must have a 'default' variant")
        if ":" in self.name:
            raise ValueError(f"agent name '{self.name}' must not contain ':'")


@dataclass(frozen=True)
class TrainerSpec:
    """A trainer (``ppo``, ``ddppo``, ``bc``, ``dagger``) or the evaluate-only ``none``."""

    name: str
    entry_point: str
    description: str
    policy_defaults: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    """Fields of the policy section (``benchmark.core.config.PolicyConfig``) this trainer
    sets otherwise than the paper's defaults (the imitation trainers: no previous action)."""


@dataclass(frozen=True)
class ProfileSpec:
    """A named set of config overrides (``smoke``, ``mini``, ``paper``)."""

    name: str
    description: str
    overrides: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    task_overrides: Mapping[str, Mapping[str, Any]] = field(
        default_factory=lambda: MappingProxyType({})
    )
    """Task name -> overrides applied last (a task's own budget)."""
    env_overrides: Mapping[str, Mapping[str, Any]] = field(
        default_factory=lambda: MappingProxyType({})
    )
    """Env section class name (``NavEnvConfig``: every navigation task) -> overrides
    applied after ``overrides``, before ``task_overrides``: keys of that section only."""
    trainers: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    """Task name -> the trainer a run uses under this profile when ``--trainer`` is not
    given (default: the task's ``default_trainer``)."""
    trainer_overrides: Mapping[str, Mapping[str, Any]] = field(
        default_factory=lambda: MappingProxyType({})
    )
    """Trainer name -> overrides applied after the task's (mini: its imitation trainers'
    feedforward policy)."""

    def resolved(self, task: str, trainer: str | None = None) -> dict[str, Any]:
        """The overrides of this profile for ``task`` (and ``trainer``: its own last)."""
        section = TASKS.get(task).env_config.rpartition(":")[2]
        return {
            **self.overrides,
            **self.env_overrides.get(section, {}),
            **self.task_overrides.get(task, {}),
            **(self.trainer_overrides.get(trainer, {}) if trainer is not None else {}),
        }


S = TypeVar("S", bound=_Spec)


class Registry(Generic[S]):
    """Name -> spec, strict about duplicates and unknown names."""

    def __init__(self, kind: str):
        self.kind = kind
        self._specs: dict[str, S] = {}

    def register(self, spec: S) -> S:
        if spec.name in self._specs:
            raise DuplicateNameError(f"{self.kind} '{spec.name}' is already registered")
        self._specs[spec.name] = spec
        return spec

    def get(self, name: str) -> S:
        try:
            return self._specs[name]
        except KeyError:
            raise UnknownNameError(self.kind, name, self._specs) from None

    def load(self, name: str) -> Any:
        """Import and return the entry point of ``name``."""
        spec = self.get(name)
        if not entry_point_exists(spec.entry_point):
            raise NotAvailableError(
                f"{self.kind} '{name}' is registered but not implemented in this version "
                f"({spec.entry_point} is missing)"
            )
        return load_entry_point(spec.entry_point)

    def available(self, name: str) -> bool:
        return entry_point_exists(self.get(name).entry_point)

    def names(self) -> list[str]:
        return list(self._specs)

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __iter__(self) -> Iterator[S]:
        return iter(self._specs.values())

    def __len__(self) -> int:
        return len(self._specs)


TASKS: Registry[TaskSpec] = Registry("task")
AGENTS: Registry[AgentSpec] = Registry("agent")
TRAINERS: Registry[TrainerSpec] = Registry("trainer")


class _Profiles(Registry[ProfileSpec]):
    """Profiles are checked against every task when registered (once the tasks are)."""

    def register(self, spec: ProfileSpec) -> ProfileSpec:
        if _loaded:
            for check in PROFILE_CHECKS:
                check(spec)
        return super().register(spec)


PROFILES: Registry[ProfileSpec] = _Profiles("profile")

# benchmark.core.config adds the profile check (it needs the run config, which needs the
# registry: the hook keeps the import one-way).
_BUILTIN_MODULES = (
    "benchmark.core.config",
    "benchmark.profiles",
    "tasks",
    "baselines",
    "baselines.trainers",
)
#: Called with every profile once the built-ins are registered, and with each profile
#: registered after that: ``benchmark.core.config.check_profile``.
PROFILE_CHECKS: list[Callable[[ProfileSpec], None]] = []
_loaded = False


def load_builtins() -> None:
    """Import the one registration module of each package (idempotent)."""
    global _loaded
    if _loaded:
        return
    for module in _BUILTIN_MODULES:
        importlib.import_module(module)
    _loaded = True
    for profile in PROFILES:
        for check in PROFILE_CHECKS:
            check(profile)


def resolve_agent(name: str) -> tuple[AgentSpec, str]:
    """Split ``family[:variant]`` and check both parts.

    >>> load_builtins()
    >>> resolve_agent("random")[1]
    'default'
    """
    family, _, variant = name.partition(":")
    spec = AGENTS.get(family)
    variant = variant or "default"
    if variant not in spec.variants:
        raise UnknownNameError("variant", variant, spec.variants, where=f"of agent '{family}'")
    return spec, variant


def default_trainer(profile: str, task: str) -> str:
    """The trainer a learned agent's run of ``task`` uses under ``profile`` when no
    ``--trainer`` is given: the profile's choice for the task, else the task's own."""
    load_builtins()
    return PROFILES.get(profile).trainers.get(task) or TASKS.get(task).default_trainer


def register_task(**kwargs: Any) -> TaskSpec:
    return TASKS.register(TaskSpec(**kwargs))


def register_agent(**kwargs: Any) -> AgentSpec:
    return AGENTS.register(AgentSpec(**kwargs))


def register_trainer(**kwargs: Any) -> TrainerSpec:
    return TRAINERS.register(TrainerSpec(**kwargs))
