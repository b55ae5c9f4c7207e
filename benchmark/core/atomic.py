"""Atomic file writes: a reader sees a file's old content or its new one, never a part."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO


def file_mode() -> int:
    """The mode a new file gets under this process's umask (0o666 less the umask): what
    ``open()`` would give, and what the atomic writer gives its temp file (``mkstemp``
    makes it 0600 whatever the umask, so others sharing ``results/`` could not read it)."""
    with contextlib.suppress(OSError, ValueError, IndexError):  # Linux 4.7+: read it
        for line in Path("/proc/self/status").read_text().splitlines():  # without setting
            if line.startswith("Umask:"):  # it (os.umask sets; racy with threads)
                return 0o666 & ~int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_file(path: Path) -> Iterator[BinaryIO]:
    """A binary file to write ``path`` through: a temp file beside it, renamed to ``path``
    (``os.replace``) when the block ends without an error, so a reader sees the old
    content or the new, never a part. The file gets the umask's mode (:func:`file_mode`);
    a failed write leaves no temp file, and its error names ``path``."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:
        if err.filename is None:
            err.filename = str(path)
        raise
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), file_mode())
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError) and err.filename in (None, tmp):
            err.filename = str(path)  # a failed write() names no file: the CLI's line does
        raise


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`atomic_file`)."""
    with atomic_file(path) as fh:
        fh.write(data)


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(
        path, (json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n").encode()
    )
