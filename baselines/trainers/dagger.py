"""DAgger: BC on oracle demos, then rounds of {roll out a beta-mixture of policy and
oracle, label every visited state with the oracle, aggregate, refit} (Ross et al. 2011).

``il.dagger_beta0`` is the oracle's share in the first round's rollouts, multiplied by
``il.dagger_beta_decay`` each round; ``il.dagger_episodes`` episodes are added per round
and each refit runs ``il.dagger_epochs`` epochs (default: ``il.epochs``).
Each round's data is its own LeRobotDataset under the run's data directory, so an
interrupted run resumes from the last finished round.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from baselines.trainers import common
from benchmark.core import config as config_mod


def train(cfg: config_mod.RunConfig, run: Any, *, progress: bool = True) -> Callable[[], Any]:
    session = common.ImitationSession(cfg, run, progress=progress)
    if session.round > cfg.il.dagger_iterations:  # resumed after the last refit: evaluate
        return session.finish()
    data = session.demos()
    if session.round < 1:
        session.fit(data, epochs=cfg.il.epochs, stage="bc", next_round=1)
    for it in range(session.round - 1, cfg.il.dagger_iterations):
        beta = cfg.il.dagger_beta0 * cfg.il.dagger_beta_decay**it
        data = data.cat([data, session.rollouts(it, beta)])
        epochs = cfg.il.dagger_epochs or cfg.il.epochs
        session.fit(data, epochs=epochs, stage=f"dagger{it + 1}", next_round=it + 2)
    return session.finish()
