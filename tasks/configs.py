"""Each task's ``env`` section of the run config (LeRobot's per-env config classes are the
model): ``--set env.KEY=...`` accepts exactly the fields of the section of the run's task,
and a key of another task's section is an error naming the task. A task names its section
in its registration (``TaskSpec.env_config``, ``tasks/__init__.py``); the base class,
with the image resolution every task has, is ``benchmark.core.config.EnvConfig``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from benchmark.core.config import DIFFICULTIES, EnvConfig, setting
from benchmark.core.errors import UnknownNameError
from benchmark.core.registry import TASKS, load_entry_point


@dataclass
class NavEnvConfig(EnvConfig):
    """Navigation's ``env`` section (imagenav, imagenav-pano, imagenav-perturbed):
    observation and episode settings (docs/reference.md §1; docs/architecture.md "Tasks")."""

    max_episode_steps: int = setting(1000, bounds=(1, None))
    """Step cap while training (FGPrompt ppo config: 1000)."""
    eval_max_episode_steps: int = setting(500, bounds=(1, None))
    """Step cap while evaluating (FGPrompt eval config: 500)."""
    train_dataset: str = "houses"
    """Procedural scene dataset for training (the Gibson analog)."""
    train_episodes_per_scene: int = setting(9000, bounds=(1, None))
    """Training episodes sampled per scene (paper: 9k per Gibson training scene)."""
    train_scenes: int = setting(72, bounds=(1, None))
    """Training scenes used (houses has 72, as Gibson's ImageNav training split)."""
    train_difficulties: tuple[str, ...] = setting((), choices=DIFFICULTIES, noun="bin")
    """Training episodes only of these difficulty bins (easy, medium, hard); () = all, as
    the paper. A curriculum of short goals for CPU-scale imitation (docs/reference.md §8)."""
    train_goal_min_wall: float = 0.0
    """Training episodes only with goal images that see at least this far (m) before a
    wall (``tasks.episodes.goal_wall_distance``); 0 keeps all, as the paper. Only for goal
    images taken with the agent's camera (imagenav, -pano, -nobg). Evaluation splits are
    never filtered; ``benchmark goal-views`` reports them by wall distance."""
    train_scene_repeat_episodes: int = setting(10, bounds=(1, None))
    """Consecutive training episodes drawn from one scene before switching. habitat's
    episode iterator also groups episodes by scene (it switches after
    ``max_scene_repeat_steps: 10000`` steps, i.e. hundreds of episodes); a scene switch here
    costs ~0.4 s against ~25 ms for a same-scene reset."""

    @property
    def train_step_cap(self) -> int:
        return self.max_episode_steps

    def check_split(self, dataset: str, split: str, task: str = "") -> None:
        """Raise a one-line error unless ``dataset/split`` is an episode split of a
        navigation dataset (``val-b`` included) that ``task`` can use: its env class's own
        ``check_split``, where it has one (instance ImageNav: multi-room houses, no split
        B; ``imagenav-nobg``: MiniWorld only)."""
        from tasks.episodes import resolve_split

        resolve_split(dataset, split)
        if task:
            own = getattr(load_entry_point(TASKS.get(task).entry_point), "check_split", None)
            if own is not None:
                own(dataset, split)


@dataclass
class RearrangeEnvConfig(EnvConfig):
    """Rearrangement's ``env`` section (tasks/rearrange.py): decision-level episodes on the
    ``tabletop`` layouts, the same decision cap when training and evaluating."""

    max_decisions: int = setting(12, bounds=(1, None))
    """Decisions per episode, training and evaluating, before it is truncated (an oracle
    needs at most 7: a pick and a place per misplaced object, then done)."""
    train_dataset: ClassVar[str] = "tabletop"
    """The layouts trained on: the task has only ``tabletop`` (train/val streams)."""

    @property
    def train_step_cap(self) -> int:
        return self.max_decisions

    def check_split(self, dataset: str, split: str, task: str = "") -> None:
        """Raise a one-line error unless ``dataset/split`` is ``tabletop/train|val``."""

        del task
        if dataset != self.train_dataset:
            raise UnknownNameError(
                "dataset", dataset, (self.train_dataset,), where="for task rearrange"
            )
        if split not in SPLITS:
            raise UnknownNameError("split", split, SPLITS, where="for task rearrange")


SPLITS = ("train", "val", "val-hard")
"""The layout streams of ``tabletop`` (tasks/rearrange_scene.py uses the same): ``train`` and
``val`` move 1-3 of the 5 objects, ``val-hard`` (held-out, evaluation only) moves 4 or 5."""
MOVED = {"train": (1, 3), "val": (1, 3), "val-hard": (4, 5)}
"""How many objects each split's layouts move (inclusive range)."""
