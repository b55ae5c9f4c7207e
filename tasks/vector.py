"""Vectorised navigation envs: one subprocess (and one OpenGL context) per env.

Workers start with ``forkserver`` (``spawn`` where it is missing), never ``fork``: a forked
child of a process that has rendered hangs in OpenGL (docs/reference.md §7). ``num_envs=1``
with ``asynchronous=False`` gives an in-process ``SyncVectorEnv`` for debugging.

Example:
    >>> envs = make_vector_env("imagenav", 2, per_difficulty=2)  # doctest: +SKIP
    >>> obs, infos = envs.reset(seed=0)  # doctest: +SKIP
"""

from __future__ import annotations

import functools
import multiprocessing as mp
from typing import Any

import gymnasium

from benchmark.core.registry import TASKS, load_builtins
from tasks.contract import construct


def _make(entry_point: Any, kwargs: dict[str, Any]) -> gymnasium.Env:

    # The class itself, as evaluation builds it (tasks.contract.construct), not through
    # gymnasium.make (whose TimeLimit would take the task's own step cap).
    return entry_point(**kwargs) if callable(entry_point) else construct(entry_point, kwargs)


def make_vector_env(
    task: str,
    num_envs: int,
    *,
    asynchronous: bool = True,
    autoreset_mode: str = "NextStep",
    **kwargs: Any,
) -> gymnasium.vector.VectorEnv:
    """``num_envs`` copies of a suite task (``imagenav``) or gymnasium id.

    Args:
        task: suite task name or gymnasium id.
        num_envs: number of environments (= worker processes when asynchronous).
        asynchronous: subprocess workers (True) or all in this process.
        autoreset_mode: gymnasium's ``NextStep`` (its default) or ``SameStep`` (the
            trainers: the observation returned with ``done`` starts the next episode).
        **kwargs: constructor arguments of the env (dataset, split, resolution, ...).
    """

    load_builtins()
    entry_point = TASKS.get(task).entry_point if task in TASKS else gymnasium.spec(task).entry_point
    fns = [functools.partial(_make, entry_point, dict(kwargs)) for _ in range(num_envs)]
    if not asynchronous:
        return gymnasium.vector.SyncVectorEnv(fns, autoreset_mode=autoreset_mode)
    methods = mp.get_all_start_methods()
    context = "forkserver" if "forkserver" in methods else "spawn"
    return gymnasium.vector.AsyncVectorEnv(
        fns, context=context, shared_memory=True, autoreset_mode=autoreset_mode, worker=_worker
    )


class _ParentPipe:
    """A worker's end of its pipe, for which a parent that is gone (killed, so the pipe
    reads EOF or cannot be written) ends the worker quietly: gymnasium's worker would
    report it as an error to a parent that is not there, as a traceback on the terminal."""

    def __init__(self, pipe: Any) -> None:
        self._pipe = pipe

    def recv(self) -> Any:
        try:
            return self._pipe.recv()
        except (EOFError, ConnectionResetError):
            raise SystemExit(0) from None

    def send(self, obj: Any) -> None:
        try:
            self._pipe.send(obj)
        except (BrokenPipeError, ConnectionResetError):
            raise SystemExit(0) from None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._pipe, name)


def _worker(index: int, env_fn: Any, pipe: Any, *rest: Any) -> None:
    """gymnasium's async worker on a :class:`_ParentPipe` (a ``SystemExit`` is not among
    the errors it catches and reports, so a dead parent ends it through its ``finally``)."""
    from gymnasium.vector.async_vector_env import _async_worker

    _async_worker(index, env_fn, _ParentPipe(pipe), *rest)
