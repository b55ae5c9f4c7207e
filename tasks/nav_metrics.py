"""Navigation measures and ZER's reward potential, pure functions of distances and angles
(habitat's SPL / SoftSPL, docs/reference.md §3; ZER's reward, docs/reference.md §2).
Used by the ImageNav envs (``tasks/imagenav.py``) and their tests."""

from __future__ import annotations

import math

SUCCESS_DISTANCE = 1.0
"""Success radius in m (ZER / habitat ImageNav, docs/reference.md §1-3)."""


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def zer_potential(geodesic: float, angle: float) -> float:
    """ZER's D: geodesic distance plus the view angle near the goal, else plus pi."""
    return geodesic + (angle if geodesic <= SUCCESS_DISTANCE else math.pi)


def spl(success: bool, d_start: float, path_length: float) -> float:
    """habitat SPL: success * d_start / max(d_start, path length)."""
    return float(success) * d_start / max(d_start, path_length) if d_start > 0 else float(success)


def soft_spl(d_end: float, d_start: float, path_length: float) -> float:
    """habitat SoftSPL: max(0, 1 - d_end / d_start) * d_start / max(d_start, path)."""
    if d_start <= 0:
        return 1.0
    return max(0.0, 1.0 - d_end / d_start) * d_start / max(d_start, path_length)
