"""``--set`` values: a command-line string parsed against a config field's type.

Every value is parsed to the field's type and checked: a list's items against the
field's ``choices``, numbers finite and not negative, no control characters, so a typo
is a one-line ``UsageError``, never a silently odd setting.
"""

from __future__ import annotations

import contextlib
import math
import typing
from typing import Any

from benchmark.core.errors import UnknownNameError, UsageError


def parse_value(key: str, raw: Any, hint: Any, rules: dict[str, Any] | None = None) -> Any:
    """Parse a command-line string (or check a typed value) against the field type, and a
    list's items against the field's ``choices`` (``rules``: its :func:`setting` metadata)."""
    is_tuple = typing.get_origin(hint) is tuple
    if isinstance(raw, str):
        value = _parse_str(key, raw, hint, is_tuple)
    else:
        value = tuple(raw) if is_tuple and isinstance(raw, list) else raw
        if hint is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
    for item in value if isinstance(value, tuple) else ():
        if not isinstance(item, str) or any(not ch.isprintable() for ch in item):
            raise UsageError(f"invalid value {raw!r} for --set {key}: expected a list of names")
    names, noun = (rules or {}).get("choices", (None, ""))
    for item in value if names is not None and isinstance(value, tuple) else ():
        if item not in names:
            raise UnknownNameError(noun, item, names, where=f"in --set {key}")
    expected = tuple if is_tuple else hint
    if not isinstance(value, expected) or (hint in (int, float) and isinstance(value, bool)):
        raise UsageError(f"invalid value {raw!r} for --set {key}: expected {expected.__name__}")
    if hint is float and not math.isfinite(value):
        raise UsageError(f"invalid value {raw!r} for --set {key}: expected a finite number")
    if hint in (int, float) and value < 0:
        raise UsageError(f"invalid value {raw!r} for --set {key}: must be >= 0")
    if isinstance(value, str) and any(not ch.isprintable() for ch in value):
        raise UsageError(f"invalid value {raw!r} for --set {key}: holds a control character")
    return value


def _parse_str(key: str, raw: str, hint: Any, is_tuple: bool) -> Any:
    text = raw.strip()
    if is_tuple:
        return tuple(part.strip() for part in text.split(",") if part.strip())
    if hint is bool:
        if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
            raise UsageError(f"invalid value '{raw}' for --set {key}: expected true or false")
        return text.lower() in ("true", "1", "yes")
    if hint is float:
        try:
            return float(text)
        except ValueError:
            raise UsageError(f"invalid value '{raw}' for --set {key}: expected float") from None
    if hint is int:
        with contextlib.suppress(ValueError):
            return int(text.replace("_", ""))
        try:  # allow 5e6 for step counts, but not 2.5
            as_float = float(text)
        except ValueError:
            as_float = float("nan")
        if as_float.is_integer():
            return int(as_float)
        raise UsageError(f"invalid value '{raw}' for --set {key}: expected int")
    return text


def parse_set_args(items: list[str]) -> dict[str, str]:
    """``["a.b=1", "c=x"]`` -> ``{"a.b": "1", "c": "x"}``; malformed items are errors."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--set expects key=value, got '{item}'")
        out[key.strip()] = value.strip()
    return out
