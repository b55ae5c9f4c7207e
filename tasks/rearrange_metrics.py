"""Rearrangement metrics of ai2thor-rearrangement, adapted to a tabletop (pure functions).

ai2thor-rearrangement (``rearrange/tasks.py::metrics``; docs/reference.md §4) scores each object
by an *energy* that is 0 when the object is back in place: with IoU the overlap of the
object's box now and in the goal ("unshuffled") state,

    energy = 0.5 * max(1 - IoU / 0.5, 0) + 0.5 * min(d / D, 1)   (the d term only if IoU = 0)

where d is the smallest distance between a corner of one box and a corner of the other.
ai2thor uses D = 2.0 m for rooms several metres across; the tabletop workspace here is
about 0.35 m x 0.45 m, so D defaults to 0.2 m (the same ratio to the space an object can
be moved in). Openness and broken terms do not apply on a tabletop.

Boxes are axis-aligned 3D boxes ``(xmin, ymin, zmin, xmax, ymax, zmax)``. For objects
resting upright on the table their IoU is the IoU of their footprints; an object that is
held, stacked or fallen off has no height overlap with its goal box, hence IoU 0.

Episode metrics from the per-object energies at the start and at the end:
Success = 1 iff every end energy is 0; % Fixed Strict = the fraction of initially
misplaced objects that end in place, but 0 if any object that started in place ends
misplaced; E = end energy / start energy (lower is better).

Example:
    >>> a = (0.0, 0.0, 0.0, 0.04, 0.04, 0.04)
    >>> box_iou(a, a)
    1.0
    >>> object_energy(a, a)
    0.0
    >>> episode_metrics([0.0, 0.6], [0.0, 0.0])["success"]
    1.0
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

IOU_THRESHOLD = 0.5
"""IoU at or above which the overlap term is 0 (ai2thor-rearrangement)."""
DISTANCE_SCALE = 0.2
"""D in metres: ai2thor's 2.0 m scaled to a tabletop (module docstring)."""
ENERGY_EPS = 1e-9
"""Energies at or below this count as 0 (an object in place)."""

Box = Sequence[float]


def quaternion_matrix(q: Sequence[float]) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion ``(w, x, y, z)`` (SAPIEN's order)."""
    w, x, y, z = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def box_from_pose(
    position: Sequence[float], rotation: np.ndarray, half_extents: Sequence[float]
) -> tuple[float, ...]:
    """The axis-aligned world box of an oriented box.

    Args:
        position: centre ``(x, y, z)`` in metres.
        rotation: 3x3 rotation matrix of the object.
        half_extents: half sizes along the object's own axes.

    Returns:
        ``(xmin, ymin, zmin, xmax, ymax, zmax)``.
    """
    reach = np.abs(np.asarray(rotation, dtype=float)) @ np.asarray(half_extents, dtype=float)
    centre = np.asarray(position, dtype=float)
    return (*(centre - reach).tolist(), *(centre + reach).tolist())


def box_iou(a: Box, b: Box) -> float:
    """Intersection over union of two axis-aligned 3D boxes (0 when disjoint)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    overlap = np.clip(np.minimum(a[3:], b[3:]) - np.maximum(a[:3], b[:3]), 0.0, None)
    inter = float(np.prod(overlap))
    union = float(np.prod(a[3:] - a[:3]) + np.prod(b[3:] - b[:3])) - inter
    return inter / union if union > 0 else 0.0


def box_corners(box: Box) -> np.ndarray:
    """The 8 corners of an axis-aligned box, shape (8, 3)."""
    box = np.asarray(box, dtype=float)
    lo, hi = box[:3], box[3:]
    return np.array([[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)])


def min_corner_distance(a: Box, b: Box) -> float:
    """Smallest distance between a corner of ``a`` and a corner of ``b`` (metres)."""
    ca, cb = box_corners(a), box_corners(b)
    return float(np.min(np.linalg.norm(ca[:, None, :] - cb[None, :, :], axis=-1)))


def object_energy(current: Box, goal: Box, distance_scale: float = DISTANCE_SCALE) -> float:
    """Energy of one object: 0 in place (IoU >= 0.5), up to 1 far away (module docstring)."""
    iou = box_iou(current, goal)
    energy = 0.5 * max(1.0 - iou / IOU_THRESHOLD, 0.0)
    if iou == 0.0:  # ai2thor adds the distance term only for disjoint boxes
        energy += 0.5 * min(min_corner_distance(current, goal) / distance_scale, 1.0)
    return energy


def episode_metrics(start: Sequence[float], end: Sequence[float]) -> dict[str, float]:
    """Success, % Fixed Strict and E from per-object energies at episode start and end.

    Args:
        start: energy of each object when the episode began.
        end: energy of the same objects, same order, when it ended.

    Returns:
        ``success``, ``fixed_strict``, ``energy_start``, ``energy_end``,
        ``energy_remaining`` (E) and ``num_misplaced_start``/``num_misplaced_end``.

    Raises:
        ValueError: if the two sequences differ in length.
    """
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    if start.shape != end.shape:
        raise ValueError(f"start has {start.shape} energies but end has {end.shape}")
    was_misplaced, is_misplaced = start > ENERGY_EPS, end > ENERGY_EPS
    if np.any(~was_misplaced & is_misplaced):
        fixed_strict = 0.0  # an object that was in place got disturbed
    elif was_misplaced.any():
        fixed_strict = float(np.mean(~is_misplaced[was_misplaced]))
    else:
        fixed_strict = 1.0  # nothing to fix and nothing broken
    energy_start, energy_end = float(start.sum()), float(end.sum())
    return {
        "success": float(not is_misplaced.any()),
        "fixed_strict": fixed_strict,
        "energy_start": energy_start,
        "energy_end": energy_end,
        # ai2thor reports 0 when nothing was misplaced at the start
        "energy_remaining": energy_end / energy_start if energy_start > ENERGY_EPS else 0.0,
        "num_misplaced_start": int(was_misplaced.sum()),
        "num_misplaced_end": int(is_misplaced.sum()),
    }
