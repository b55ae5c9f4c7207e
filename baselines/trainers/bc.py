"""Behaviour cloning: record oracle demonstrations (LeRobotDataset), then fit the policy."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from baselines.trainers import common
from benchmark.core import config as config_mod


def train(cfg: config_mod.RunConfig, run: Any, *, progress: bool = True) -> Callable[[], Any]:
    session = common.ImitationSession(cfg, run, progress=progress)
    if session.round < 1:  # a resumed, finished fit is not redone
        session.fit(session.demos(), epochs=cfg.il.epochs, stage="bc", next_round=1)
    return session.finish()
