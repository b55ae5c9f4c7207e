"""A tiny image-goal task for trainer tests: cheap, deterministic, needs the goal image.

The observation is a solid-colour image (one of K colours), the goal image another;
FORWARD (1) cycles the colour, STOP (0) ends the episode and succeeds iff the colours
match; other actions do nothing. ZER-like reward: +10 on a successful STOP, -0.01 a step.
Registered only by the tests that import it (never in the suite's registry).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from benchmark.core.config import EnvConfig
from benchmark.core.registry import TASKS, TaskSpec
from tasks.contract import Metric

COLOURS = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 0]], dtype=np.uint8)
GYM_ID = "fgbench-test/ToyGoal-v0"


@dataclass
class ToyEnvConfig(EnvConfig):
    """The toy task's ``env`` section."""

    max_episode_steps: int = 10
    train_dataset: ClassVar[str] = "toy"

    @property
    def train_step_cap(self) -> int:
        return self.max_episode_steps


class ToyGoalEnv(gymnasium.Env):
    metadata = {"render_modes": []}  # noqa: RUF012
    METRICS = (Metric("success", "rate", summary=True), Metric("num_steps", "count"))

    @classmethod
    def config_kwargs(
        cls, cfg: Any, *, dataset: str, split: str, training: bool, plan: list | None = None
    ) -> dict:
        del training, plan
        return {
            "resolution": cfg.env.resolution,
            "max_episode_steps": cfg.env.max_episode_steps,
            "split": split,
            "dataset": dataset,
        }

    @classmethod
    def eval_plan(cls, dataset: str, split: str, per_level: int) -> list[dict]:
        return [
            {
                "episode_id": f"toy-{i}",
                "scene_id": "toy",
                "info": {"difficulty": "all"},
                "reset": {},
            }
            for i in range(per_level)
        ]

    def dart_action(self, gen: np.random.Generator) -> int:
        return int(gen.integers(1, 4))

    def __init__(
        self,
        resolution: int = 64,
        max_episode_steps: int = 10,
        split: str = "train",
        dataset: str = "toy",
    ):
        self.size, self.max_steps = resolution, max_episode_steps
        img = spaces.Box(0, 255, (resolution, resolution, 3), np.uint8)
        self.observation_space = spaces.Dict({"rgb": img, "imagegoal": img})
        self.action_space = spaces.Discrete(4)

    def _obs(self):
        def full(c):
            return np.broadcast_to(COLOURS[c], (self.size, self.size, 3)).copy()

        return {"rgb": full(self.cur), "imagegoal": full(self.goal)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.cur, self.goal = (int(x) for x in self.np_random.integers(0, len(COLOURS), 2))
        self.t = 0
        return self._obs(), {}

    def oracle_action(self) -> int:
        """The expert: cycle to the goal colour, then STOP."""
        return 0 if self.cur == self.goal else 1

    def step(self, action):
        if not self.action_space.contains(int(action)):
            raise ValueError(f"action {action} out of range")
        self.t += 1
        reward, done, success = -0.01, False, 0.0
        if action == 1:
            self.cur = (self.cur + 1) % len(COLOURS)
        elif action == 0:
            done, success = True, float(self.cur == self.goal)
            reward += 10.0 * success
        trunc = not done and self.t >= self.max_steps
        info = {"success": success, "num_steps": self.t} if (done or trunc) else {}
        return self._obs(), reward, done, trunc, info


def register_toy() -> TaskSpec:
    if GYM_ID not in gymnasium.registry:
        gymnasium.register(GYM_ID, entry_point="tests.support.toy_tasks:ToyGoalEnv")
    if "toy" not in TASKS:
        spec = TaskSpec(
            "toy",
            "tests.support.toy_tasks:ToyGoalEnv",
            "test-only colour goal",
            GYM_ID,
            "none",
            eval_splits=(("toy", "val"),),
            env_config="tests.support.toy_tasks:ToyEnvConfig",
        )
        TASKS.register(spec)
    return TASKS.get("toy")
