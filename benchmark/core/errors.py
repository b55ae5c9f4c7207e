"""Errors that the command line reports as one line and exit code 2.

Everything a user can get wrong (a name, a ``--set`` value, a checkpoint, a dataset, a
missing graphics library) raises a :class:`UsageError` subclass with a message that names
the bad value and, where there is a finite set, the valid ones.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class UsageError(Exception):
    """Bad input from the user; the CLI prints ``str(err)`` on one line and exits 2."""

    exit_code = 2


class UnknownNameError(UsageError, KeyError):
    """A name that is not registered (task, agent, variant, trainer, profile, key)."""

    def __init__(self, kind: str, name: str, valid: Iterable[str], where: str = ""):
        self.kind, self.name, self.valid = kind, name, sorted(valid)
        hint = difflib.get_close_matches(name, self.valid, n=1)
        did_you_mean = f" (did you mean '{hint[0]}'?)" if hint else ""
        listing = ", ".join(self.valid) or "(none)"
        where = f" {where}" if where else ""
        super().__init__(
            f"unknown {kind} '{name}'{where}{did_you_mean}; valid {plural(kind)}: {listing}"
        )

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0])


def plural(noun: str) -> str:
    """``bin`` -> ``bins``, ``policy memory`` -> ``policy memories``."""
    if noun.endswith("y") and noun[-2:-1] not in "aeiou":
        return noun[:-1] + "ies"
    return noun + "s"


class DuplicateNameError(ValueError):
    """Registering a name twice is a programming error, not a user error."""


class NotAvailableError(UsageError):
    """A registered component whose implementation is not in this version."""


class GraphicsUnavailableError(UsageError):
    """No EGL (MiniWorld) or Vulkan (ManiSkill/SAPIEN) device could be opened."""


def one_line(text: str) -> str:
    """``text`` with every control character (a newline, a carriage return, a NUL a user
    typed into a value) written as its escape: a message stays one line on a terminal.

    >>> one_line("invalid value '0\\r0'")
    "invalid value '0\\\\r0'"
    """
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)


def reason(err: BaseException) -> str:
    """The first line of an exception's message, or its type name: for one-line errors."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__
