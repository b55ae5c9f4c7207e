"""Reference agents that need no training, and the Agent protocol all agents implement.

``random`` and ``blind`` bound results from below (the goal and vision are needed);
``oracle`` follows the geodesic field of the task's privileged state and proves the
episodes solvable (it is also the demonstrator for imitation).

The protocol (learned policies implement the same two methods)::

    agent.reset(env, seed)      # at each episode start; env is the *unwrapped* env
    action = agent.act(obs, info)   # obs/info as returned by env.reset / env.step

Navigation envs expose, for privileged agents: ``agent_pose() -> (x, z, yaw)``,
``goal_pose() -> (x, z, yaw)``, ``geodesic_distance((x, z))`` and ``is_free((x, z))``
(MiniWorld's own collision test); see ``tasks/imagenav.py``.
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

import numpy as np

from benchmark.core.seeding import rng
from tasks.nav_actions import FORWARD, FORWARD_STEP, LEFT, RIGHT, STOP, TURN_STEP

_TURN = math.radians(TURN_STEP)
_STEP = FORWARD_STEP


@runtime_checkable
class Agent(Protocol):
    """What ``benchmark.evaluation.evaluate`` drives: one episode at a time."""

    def reset(self, env: Any, seed: int) -> None:
        """Start an episode; ``env`` is the unwrapped env, ``seed`` the episode's seed."""

    def act(self, obs: dict, info: dict) -> int:
        """The next action for the latest observation and info."""


def _pick(gen, lo: int, hi: int, info: dict) -> int:
    """A uniform action in ``lo..hi-1``, among those the task's ``action_mask`` allows
    (if it sends one, and allows any of them)."""
    mask = info.get("action_mask")
    if mask is not None:
        allowed = np.flatnonzero(np.asarray(mask, dtype=bool)[lo:hi]) + lo
        if len(allowed):
            return int(allowed[gen.integers(len(allowed))])
    return int(lo + gen.integers(hi - lo))


class RandomAgent:
    """Uniformly random actions, STOP included, seeded per episode (among the allowed
    ones where the task sends an ``action_mask``, as the learned agents act)."""

    def __init__(self, variant: str = "default", **_: Any):
        self.variant = variant
        self._rng = rng("random-agent", 0)

    def reset(self, env: Any, seed: int) -> None:
        self._rng = rng("random-agent", seed)
        self._n = int(env.action_space.n)

    def act(self, obs: dict, info: dict) -> int:
        return _pick(self._rng, 0, self._n, info)


class BlindAgent:
    """No goal, no vision: walk straight, turn 90 deg (seeded side) on a bump, STOP at a budget.

    It reads only ``info["collided"]`` (a bump sensor). ``stop_after`` (default 40 steps,
    about an oracle episode's length here) is when it calls STOP, which succeeds only if the
    wander happened to end near the goal. On decision-level tasks (an env with
    ``done_action``: rearrange) it makes three seeded pick/place pairs (among the allowed
    ones where the task sends an ``action_mask``) and then says done.
    """

    def __init__(self, variant: str = "default", stop_after: int = 40, **_: Any):
        self.variant, self.stop_after = variant, stop_after
        self._rng = rng("blind-agent", 0)
        self._queue: list[int] = []
        self._t = 0

    def reset(self, env: Any, seed: int) -> None:
        self._rng, self._queue, self._t = rng("blind-agent", seed), [], 0
        # Decision-level tasks (rearrange) have their own action space: there the blind
        # agent alternates seeded picks and places on random cells, then says done.
        self._done_action = getattr(env, "done_action", None)

    def act(self, obs: dict, info: dict) -> int:
        self._t += 1
        if self._done_action is not None:
            cells = self._done_action // 2
            if self._t > 6:
                return int(self._done_action)
            offset = 0 if self._t % 2 else cells  # odd: pick, even: place
            return _pick(self._rng, offset, offset + cells, info)
        if self._t >= self.stop_after:
            return STOP
        if info.get("collided") and not self._queue:
            self._queue = [LEFT if self._rng.random() < 0.5 else RIGHT] * 3
        return self._queue.pop() if self._queue else FORWARD


#: Headings (in turn steps) inside the agent's 90-degree field of view: +-30 deg.
_IN_VIEW_TURNS = 1
#: Half the field of view: a goal view further away than this is out of sight.
_HALF_FOV = math.radians(45.0)


class OracleAgent:
    """Shortest-path expert: descend the geodesic field, turn to the goal view, STOP.

    Each step it scores the 12 headings reachable by turning (multiples of 30 deg): the
    forward position of a heading must be free by MiniWorld's collision test (so it never
    collides) and its score is the geodesic distance there, plus a penalty for positions
    already visited (so it cannot cycle). It moves forward when the current heading is
    best, else turns the short way towards the best heading. Within ``stop_radius`` of
    the goal, or when no heading gets closer near the goal, it turns to within 15 deg of
    the goal view and calls STOP. Tasks that are not navigation (rearrangement) provide
    their own expert as ``env.oracle_action()``, which this agent then follows.

    ``search="left"`` (``il.expert=fixed-turn``, issue 36 item 2b) makes it an expert a
    memoryless learner can imitate: the geodesic oracle turns the short way towards a
    heading that may be out of view (the way round a wall, a door behind the agent), so
    the same image comes before a LEFT and before a RIGHT. This one turns the short way
    only when the best heading lies inside the field of view (within 30 deg) and
    otherwise always turns LEFT, which brings every heading into view within 11 turns;
    likewise it turns to the goal view the short way only within 45 deg of it. Its paths
    are the oracle's, with longer turns.
    """

    def __init__(
        self,
        variant: str = "default",
        stop_radius: float = 0.3,
        search: str = "shortest",
        **_: Any,
    ):
        if search not in ("shortest", "left"):
            raise ValueError(f"unknown oracle search {search!r}; valid: shortest, left")
        self.variant, self.stop_radius, self.search = variant, stop_radius, search
        self._env: Any = None

    def reset(self, env: Any, seed: int) -> None:
        self._env, self._arrived, self._visits = env, False, {}

    def act(self, obs: dict, info: dict) -> int:
        env = self._env
        if hasattr(env, "oracle_action"):  # tasks with their own expert (rearrange)
            return int(env.oracle_action())
        x, z, yaw = env.agent_pose()
        d = env.geodesic_distance((x, z))
        key = (round(x, 2), round(z, 2))
        self._visits[key] = self._visits.get(key, 0) + 1
        if not self._arrived:
            best_k, best = 0, math.inf
            heads = [yaw + k * _TURN for k in range(12)]  # LEFT adds +30 deg in MiniWorld
            ahead = [(x + _STEP * math.cos(h), z - _STEP * math.sin(h)) for h in heads]
            many = getattr(env, "free_points", None)
            free = many(np.array(ahead)) if many is not None else [env.is_free(p) for p in ahead]
            for k, p in enumerate(ahead):
                if not free[k]:
                    continue
                score = env.geodesic_distance(p)
                score += 0.3 * self._visits.get((round(p[0], 2), round(p[1], 2)), 0)
                turns = min(k, 12 - k)
                if score + 1e-3 * turns < best:
                    best_k, best = k, score + 1e-3 * turns
            if d <= self.stop_radius or (d < 0.8 and best >= d):
                self._arrived = True
            elif best_k == 0:
                return FORWARD
            elif self.search == "left" and min(best_k, 12 - best_k) > _IN_VIEW_TURNS:
                return LEFT
            else:
                return LEFT if best_k <= 6 else RIGHT
        gyaw = env.goal_pose()[2]
        diff = math.atan2(math.sin(gyaw - yaw), math.cos(gyaw - yaw))
        if abs(diff) <= math.radians(15.0) + 1e-6:
            return STOP
        if self.search == "left" and abs(diff) > _HALF_FOV + 1e-6:
            return LEFT
        return LEFT if diff > 0 else RIGHT
