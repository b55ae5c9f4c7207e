"""Stable seeds: every random choice in the suite derives from these.

Python's ``hash()`` of a string is salted per process (FGPrompt's released code seeds
goal views with ``RandomState(abs(hash(episode_id)))`` and so cannot reproduce them;
docs/reference.md §1). These helpers hash with BLAKE2b instead, so the same ids and seed give
the same numbers in every process and on every machine.

Example:
    >>> stable_seed("houses", "train", 3) == stable_seed("houses", "train", 3)
    True
    >>> stable_seed("a", 1) != stable_seed("a", 2)
    True
"""

from __future__ import annotations

import hashlib

import numpy as np


def stable_seed(*parts: object, bits: int = 63) -> int:
    """A non-negative integer seed from the ``repr``-free string form of ``parts``."""
    text = "\x1f".join(f"{type(p).__name__}:{p}" for p in parts)
    digest = hashlib.blake2b(text.encode("utf-8"), digest_size=8).digest()
    return int.from_bytes(digest, "little") & ((1 << bits) - 1)


def rng(*parts: object) -> np.random.Generator:
    """A numpy Generator seeded by :func:`stable_seed` of ``parts``."""
    return np.random.default_rng(stable_seed(*parts))
