"""argparse ``type=`` checks: a bad number or path fails while the command line is parsed.

Each function returns a converter for ``parser.add_argument(type=...)``. A bad value raises
``argparse.ArgumentTypeError``, which the suite's parser prints as one line naming the option,
the value and the rule, with exit code 2, before the command has created anything.

>>> at_least(1)("3")
3
>>> in_range(32, 1024)("16")
Traceback (most recent call last):
...
argparse.ArgumentTypeError: must be in [32, 1024], got 16
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path

#: Image side lengths every renderer accepts (MiniWorld's framebuffer fails below 32 px).
RESOLUTION = (32, 1024)


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got '{text}'") from None


def at_least(lo: int) -> Callable[[str], int]:
    """An integer >= ``lo``."""

    def convert(text: str) -> int:
        value = _int(text)
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {value}")
        return value

    convert.__name__ = f"integer >= {lo}"  # argparse names the type in its own messages
    return convert


def in_range(lo: int, hi: int) -> Callable[[str], int]:
    """An integer in ``[lo, hi]``."""

    def convert(text: str) -> int:
        value = _int(text)
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo}, {hi}], got {value}")
        return value

    convert.__name__ = f"integer in [{lo}, {hi}]"
    return convert


resolution = in_range(*RESOLUTION)
"""An image side length in :data:`RESOLUTION`."""


def new_file(text: str) -> Path:
    """A file to write: not a directory, in a directory that exists and is writable.

    Whether it may replace an existing file is the command's decision (``--overwrite``).
    """
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a directory; give a file path")
    folder = path.parent
    if not folder.exists():
        raise argparse.ArgumentTypeError(f"the directory of {path}, {folder}, does not exist")
    _writable(folder, f"the directory of {path}")
    return path


def new_dir(text: str) -> Path:
    """A directory to create (with its parents) or use: not a file, and writable, or
    under a writable directory if it does not exist yet."""
    path = Path(text)
    if path.exists():
        if not path.is_dir():
            raise argparse.ArgumentTypeError(f"{path} is a file, not a directory")
        _writable(path, str(path))
        return path
    ancestor = next(p for p in path.parents if p.exists())  # "/" or "." exists
    _writable(ancestor, f"{ancestor} (where {path} would be created)")
    return path


def _writable(folder: Path, what: str) -> None:
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{what}: {folder} is not a directory")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{what}: {folder} is not writable")
