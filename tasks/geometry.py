"""Navigation geometry: occupancy grids and geodesic distance fields of a house.

The grid applies MiniWorld's own collision rule (``MiniWorldEnv.intersect``: blocked iff
the agent's circle centre is closer than ``radius`` to a collidable wall segment, or
closer than ``radius + r`` to an entity of radius ``r``) at every cell centre, so
"obstacles dilated by the agent radius" is exact there, not an approximation. Cells
outside every room (strictly inside, as ``Room.point_inside``) are blocked too.

Geodesic distances come from Dijkstra over free cells with a 16-neighbourhood (the 8
king moves plus the 8 knight moves, each allowed only if the cells it sweeps are free),
whose path lengths overestimate the Euclidean shortest path by at most ~2.7% (vs ~8%
with 8 neighbours). A field is one Dijkstra from a goal (~0.1 s for a house at 0.05 m);
:class:`GeodesicCache` keeps recent fields per process.

Example:
    >>> from tasks.house_specs import HouseSpec, RoomSpec
    >>> room = RoomSpec(0.0, 4.0, 0.0, 3.0, "w", "f", "c")
    >>> grid = OccupancyGrid.build(HouseSpec("t", "t", 0, 2.5, (room,), ()))
    >>> field = grid.field((0.5, 0.5))
    >>> round(grid.distance(field, (3.5, 0.5)), 2)
    3.0
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

AGENT_RADIUS = 0.2
"""Agent radius in m; MiniWorld's default is 0.4 (doorways would need > 0.8 m), habitat's
0.1. 0.2 m is about a LoCoBot's footprint and keeps furnished rooms passable."""
CELL = 0.05
"""Grid cell side in m (a forward step is 5 cells)."""


def wall_segments(house) -> np.ndarray:
    """Collidable wall segments ``(N, 2, 2)`` in (x, z), as MiniWorld builds them.

    Each rectangular room contributes its 4 walls minus the doorways on them (MiniWorld
    makes only the parts of a wall that start at floor level collidable, so the lintel
    above a doorway is not).
    """
    segs: list[tuple[tuple[float, float], tuple[float, float]]] = []
    for idx, r in enumerate(house.rooms):
        # (axis, value, lo, hi): walls at constant x span z, walls at constant z span x.
        for axis, value, lo, hi in (
            ("x", r.max_x, r.min_z, r.max_z),
            ("z", r.min_z, r.min_x, r.max_x),
            ("x", r.min_x, r.min_z, r.max_z),
            ("z", r.max_z, r.min_x, r.max_x),
        ):
            holes = sorted(
                (d.lo, d.hi)
                for d in house.doors
                if idx in (d.a, d.b) and d.axis == axis and abs(d.value - value) < 1e-6
            )
            start = lo
            for h_lo, h_hi in [*holes, (hi, hi)]:
                if h_lo > start:
                    a, b = (value, start), (value, h_lo)
                    segs.append((a, b) if axis == "x" else (a[::-1], b[::-1]))
                start = max(start, h_hi)
    return np.asarray(segs, dtype=np.float64).reshape(-1, 2, 2)


def ray_wall_distance(segs: np.ndarray, origin: Sequence[float], heading: float) -> float:
    """Distance from ``origin`` (x, z) along MiniWorld heading ``heading`` (direction
    ``(cos h, -sin h)``, as ``Entity.dir_vec``) to the first of the wall segments ``segs``
    (``wall_segments``); inf if the ray meets none (it leaves through a doorway)."""
    d = np.array([math.cos(heading), -math.sin(heading)])
    a, e = segs[:, 0], segs[:, 1] - segs[:, 0]
    w = a - np.asarray(origin, dtype=np.float64)
    denom = d[0] * e[:, 1] - d[1] * e[:, 0]  # d x e
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / denom  # (w x e) / (d x e)
        s = (w[:, 0] * d[1] - w[:, 1] * d[0]) / denom  # (w x d) / (d x e)
    hit = (np.abs(denom) > 1e-12) & (t >= 0) & (s >= 0) & (s <= 1)
    return float(t[hit].min()) if hit.any() else math.inf


VIEW_RAYS = (-0.4, 0.0, 0.4)
"""Ray headings about a camera's view axis (rad): the central ~46 deg of a 90-deg view."""


def view_wall_distance(segs: np.ndarray, origin: Sequence[float], heading: float) -> float:
    """How far a camera at ``origin`` facing ``heading`` sees before a wall: the farthest of
    the :data:`VIEW_RAYS`' wall distances. Below ~1 m the wall fills the middle of the view
    (a goal image of nothing but a wall)."""
    return max(ray_wall_distance(segs, origin, heading + r) for r in VIEW_RAYS)


def obstacle_circles(house) -> np.ndarray:
    """``(M, 3)`` circles (x, z, radius) of objects and pictures (pictures: radius 0)."""
    rows = [(o.x, o.z, o.radius) for o in house.objects]
    rows += [(p.x, p.z, 0.0) for p in house.pictures]
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


def clearance(points: np.ndarray, segs: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """Per point, the largest agent radius that MiniWorld's collision rule allows there."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    best = np.full(len(pts), np.inf)
    for (ax, az), (bx, bz) in segs:
        abx, abz = bx - ax, bz - az
        t = ((pts[:, 0] - ax) * abx + (pts[:, 1] - az) * abz) / (abx * abx + abz * abz)
        t = np.clip(t, 0.0, 1.0)
        d = np.hypot(pts[:, 0] - (ax + t * abx), pts[:, 1] - (az + t * abz))
        np.minimum(best, d, out=best)
    for cx, cz, cr in circles:
        np.minimum(best, np.hypot(pts[:, 0] - cx, pts[:, 1] - cz) - cr, out=best)
    return best


# 16-neighbourhood, half of it (edges are added both ways): (di, dj, length in cells,
# the other cells the straight move crosses, which must be free too: no corner cutting).
def _sign(v: int) -> int:
    return 1 if v > 0 else -1


_MOVES: list[tuple[int, int, float, tuple[tuple[int, int], ...]]] = []
for _di, _dj in [(0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1)]:
    if abs(_di) + abs(_dj) == 1:
        _via: tuple[tuple[int, int], ...] = ()
    elif abs(_di) == abs(_dj):
        _via = ((_di, 0), (0, _dj))
    elif abs(_dj) == 2:
        _via = ((0, _sign(_dj)), (_di, _sign(_dj)))
    else:
        _via = ((_sign(_di), 0), (_sign(_di), _dj))
    _MOVES.append((_di, _dj, math.hypot(_di, _dj), _via))


class OccupancyGrid:
    """Free/blocked cells of a house for an agent of a given radius.

    Attributes:
        free: ``(rows, cols)`` bool, cell (i, j) has centre
            ``(x0 + (j + 0.5) * cell, z0 + (i + 0.5) * cell)``.
        navigable: free cells in the largest 4-connected free component.
    """

    def __init__(self, free: np.ndarray, x0: float, z0: float, cell: float, radius: float):
        self.free, self.x0, self.z0, self.cell, self.radius = free, x0, z0, cell, radius
        labels, count = ndimage.label(free)
        if count:
            sizes = np.bincount(labels.ravel())[1:]
            self.navigable = labels == (1 + int(np.argmax(sizes)))
        else:
            self.navigable = np.zeros_like(free)
        self._graph: csr_matrix | None = None

    @classmethod
    def build(cls, house, radius: float = AGENT_RADIUS, cell: float = CELL) -> OccupancyGrid:
        """Rasterise MiniWorld's collision rule for ``house`` (vectorised numpy)."""
        min_x, max_x, min_z, max_z = house.bounds
        cols = math.ceil((max_x - min_x) / cell)
        rows = math.ceil((max_z - min_z) / cell)
        xs = min_x + (np.arange(cols) + 0.5) * cell
        zs = min_z + (np.arange(rows) + 0.5) * cell
        gx, gz = np.meshgrid(xs, zs)
        pts = np.stack([gx.ravel(), gz.ravel()], axis=1)
        inside = np.zeros(len(pts), dtype=bool)
        for r in house.rooms:
            inside |= (
                (pts[:, 0] > r.min_x)
                & (pts[:, 0] < r.max_x)
                & (pts[:, 1] > r.min_z)
                & (pts[:, 1] < r.max_z)
            )
        free = inside.copy()
        free[inside] = (
            clearance(pts[inside], wall_segments(house), obstacle_circles(house)) >= radius
        )
        return cls(free.reshape(rows, cols), min_x, min_z, cell, radius)

    # --- coordinates ----------------------------------------------------------------
    def cell_of(self, p: Sequence[float]) -> tuple[int, int]:
        """(row, col) of the cell containing the point (x, z)."""
        return int((p[1] - self.z0) // self.cell), int((p[0] - self.x0) // self.cell)

    def center(self, i: int, j: int) -> tuple[float, float]:
        return self.x0 + (j + 0.5) * self.cell, self.z0 + (i + 0.5) * self.cell

    def in_bounds(self, i: int, j: int) -> bool:
        return 0 <= i < self.free.shape[0] and 0 <= j < self.free.shape[1]

    def is_navigable(self, p: Sequence[float]) -> bool:
        i, j = self.cell_of(p)
        return self.in_bounds(i, j) and bool(self.navigable[i, j])

    def navigable_points(self) -> np.ndarray:
        """Centres ``(K, 2)`` of all navigable cells, in row-major order."""
        i, j = np.nonzero(self.navigable)
        return np.stack([self.x0 + (j + 0.5) * self.cell, self.z0 + (i + 0.5) * self.cell], 1)

    # --- geodesics ------------------------------------------------------------------
    def graph(self) -> csr_matrix:
        """The 16-neighbour graph over navigable cells (built once, then cached)."""
        if self._graph is None:
            nav = self.navigable
            rows, cols = nav.shape
            index = np.arange(rows * cols).reshape(rows, cols)
            src, dst, w = [], [], []
            for di, dj, length, via in _MOVES:
                ok = _shifted_and(nav, [(0, 0), (di, dj), *via])
                i0, j0 = np.nonzero(ok)
                src.append(index[i0, j0])
                dst.append(index[i0 + di, j0 + dj])
                w.append(np.full(len(i0), length * self.cell))
            s, d, ww = np.concatenate(src), np.concatenate(dst), np.concatenate(w)
            self._graph = csr_matrix(
                (np.concatenate([ww, ww]), (np.concatenate([s, d]), np.concatenate([d, s]))),
                shape=(rows * cols, rows * cols),
            )
        return self._graph

    def field(self, goal: Sequence[float], limit: float = np.inf) -> np.ndarray:
        """Geodesic distance (m) from every cell centre to ``goal``; inf where unreachable.

        Raises:
            ValueError: if the goal is not on a navigable cell.
        """
        i, j = self.cell_of(goal)
        if not (self.in_bounds(i, j) and self.navigable[i, j]):
            raise ValueError(f"goal {tuple(goal)} is not navigable")
        cx, cz = self.center(i, j)
        offset = math.hypot(goal[0] - cx, goal[1] - cz)
        dist = dijkstra(self.graph(), indices=i * self.free.shape[1] + j, limit=limit)
        return (dist + offset).reshape(self.free.shape).astype(np.float32)

    def field_to_cells(self, cells: np.ndarray, limit: float = np.inf) -> np.ndarray:
        """Geodesic distance (m) from every cell centre to the nearest of ``cells`` (a
        ``(K, 2)`` array of navigable (row, col)): one multi-source Dijkstra. Instance
        ImageNav's goal is a set of view points (``tasks/instance_episodes.py``).

        Raises:
            ValueError: if ``cells`` is empty or holds a cell that is not navigable.
        """
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        if not len(cells) or not self.navigable[cells[:, 0], cells[:, 1]].all():
            raise ValueError("goal cells must be a non-empty set of navigable cells")
        index = cells[:, 0] * self.free.shape[1] + cells[:, 1]
        dist = dijkstra(self.graph(), indices=index, limit=limit, min_only=True)
        return dist.reshape(self.free.shape).astype(np.float32)

    def distance(self, field: np.ndarray, p: Sequence[float], snap: float = 0.0) -> float:
        """Geodesic distance from point ``p`` using a goal's ``field`` (inf if unreachable).

        The minimum over the navigable cells of the 3x3 block around ``p`` of
        ``field + |p - centre|``: continuous in ``p`` and exact at cell centres. With
        ``snap`` > 0 and no reachable cell in that block, the cells within ``snap`` metres
        count too: MiniWorld lets the agent through diagonal gaps into free pockets that
        the navigable component (4-connected) leaves out (found by ``benchmark soak``,
        docs/reliability.md), much as habitat snaps a point to its navmesh.
        """
        i, j = self.cell_of(p)
        best = math.inf
        for a in (i - 1, i, i + 1):
            for b in (j - 1, j, j + 1):
                if self.in_bounds(a, b) and math.isfinite(field[a, b]):
                    cx, cz = self.center(a, b)
                    best = min(best, float(field[a, b]) + math.hypot(p[0] - cx, p[1] - cz))
        if math.isfinite(best) or snap <= 0:
            return best
        r = math.ceil(snap / self.cell)
        a0, b0 = max(i - r, 0), max(j - r, 0)
        window = field[a0 : max(i + r + 1, 0), b0 : max(j + r + 1, 0)]
        a, b = np.nonzero(np.isfinite(window))
        if not len(a):
            return math.inf
        cx, cz = self.x0 + (b0 + b + 0.5) * self.cell, self.z0 + (a0 + a + 0.5) * self.cell
        offset = np.hypot(p[0] - cx, p[1] - cz)
        near = offset <= snap
        return float((window[a, b] + offset)[near].min()) if near.any() else math.inf


def _shifted_and(mask: np.ndarray, offsets) -> np.ndarray:
    """``out[i, j] = all(mask[i + di, j + dj] for di, dj in offsets)`` (False off-grid)."""
    rows, cols = mask.shape
    out = np.ones_like(mask)
    for di, dj in offsets:
        shifted = np.zeros_like(mask)
        src = mask[max(di, 0) : rows + min(di, 0), max(dj, 0) : cols + min(dj, 0)]
        shifted[max(-di, 0) : rows + min(-di, 0), max(-dj, 0) : cols + min(-dj, 0)] = src
        out &= shifted
    return out


class GeodesicCache:
    """A per-process LRU of goal fields keyed by (scene id, goal cell)."""

    def __init__(self, capacity: int = 32):
        self.capacity = capacity
        self._fields: OrderedDict[tuple, np.ndarray] = OrderedDict()

    def field(self, key: str, grid: OccupancyGrid, goal: Sequence[float]) -> np.ndarray:
        k = (key, *grid.cell_of(goal), round(goal[0], 4), round(goal[1], 4))
        return self.get(k, lambda: grid.field(goal))

    def get(self, k: tuple, compute) -> np.ndarray:
        """The field cached under ``k``, computed by ``compute()`` on a miss."""
        if k in self._fields:
            self._fields.move_to_end(k)
            return self._fields[k]
        value = compute()
        self._fields[k] = value
        if len(self._fields) > self.capacity:
            self._fields.popitem(last=False)
        return value
