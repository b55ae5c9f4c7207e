"""Run locks: an OS file lock (``flock``) on ``<run>/.lock`` while a process writes a run.

The kernel drops the lock when the process dies, however it dies, so a killed run never
blocks the next one; a live one makes a second ``run``/``--resume``/``--overwrite`` of the
same record fail with the process that holds it (``benchmark/core/runs.py``).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
import platform
from pathlib import Path
from typing import Any

from benchmark.core.errors import UsageError

#: Run locks this process holds: run directory -> its open ``.lock`` file.
_LOCKS: dict[str, Any] = {}


def hold_lock(path: Path) -> None:
    """Hold an exclusive OS lock (``flock``) on ``path/.lock`` until this process ends.

    The kernel drops it when the process dies, however it dies, so a killed run never
    blocks the next one; a live one refuses a second ``run``/``--resume``/``--overwrite``
    naming the process that holds it. Re-entrant within one process.
    """
    import fcntl

    key, lock_path = str(Path(path).resolve()), Path(path) / ".lock"
    held = _LOCKS.get(key)
    if held is not None:
        if _same_file(held, lock_path):
            return
        release_lock(path)  # the directory was moved or recreated: lock the new one
    fh = open(lock_path, "a+")  # noqa: SIM115 - held open for the process's life
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.seek(0)
        holder = fh.read().strip() or "another process"
        fh.close()
        raise UsageError(
            f"run {Path(path).name} is in use by {holder}; let it finish or stop it before "
            "running, resuming or overwriting it"
        ) from None
    if not _same_file(fh, lock_path):  # moved aside between open and flock: retry
        fh.close()
        hold_lock(path)
        return
    fh.seek(0)
    fh.truncate()
    since = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    try:
        fh.write(f"process {os.getpid()} on {platform.node()} (since {since})\n")
        fh.flush()
    except OSError as err:  # a full disk: say which file failed
        with contextlib.suppress(OSError):
            fh.close()  # (its buffered line fails to flush again)
        err.filename = str(lock_path)
        raise
    _LOCKS[key] = fh


def _same_file(fh: Any, path: Path) -> bool:
    try:
        return os.fstat(fh.fileno()).st_ino == os.stat(path).st_ino
    except OSError:
        return False


def release_lock(path: Path) -> None:
    fh = _LOCKS.pop(str(Path(path).resolve()), None)
    if fh is not None:
        fh.close()


def rekey_lock(old: Path, new: Path) -> None:
    """The run directory holding a lock of this process was renamed from ``old`` to
    ``new``: the lock (an open file in it) moved with it and stays held."""
    fh = _LOCKS.pop(str(Path(old).resolve()), None)
    if fh is not None:
        _LOCKS[str(Path(new).resolve())] = fh
