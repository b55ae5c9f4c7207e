"""The pure-data description of a house (``tasks/houses.py`` generates them,
``tasks/furnish.py`` furnishes them, ``tasks/world.py`` and ``tasks/geometry.py`` turn them
into a MiniWorld world and an occupancy grid): rooms, doorways, objects, wall pictures,
the texture and object banks they draw from, and scene ids.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# Radius of a MiniWorld MeshEnt of height 1 (radius scales with height); measured from
# MiniWorld 2.1.0's ObjMesh extents, checked against MeshEnt by tests/tasks/test_houses.py.
MESH_RADIUS_PER_HEIGHT = {
    "office_desk": 0.585919,
    "office_chair": 0.422729,
    "barrel": 0.489508,
    "cone": 0.448631,
    "medkit": 0.63017,
    "potion": 0.360055,
    "duckie": 0.670103,
    "ball_red": 0.708539,
    "ball_blue": 0.708539,
    "building": 0.639917,
    "tree_pine": 0.400435,
    "keycard": 0.392699,
}


@dataclass(frozen=True)
class StyleBank:
    """Textures (MiniWorld file stems, or ``gen:<seed>`` for generated ones) and objects."""

    walls: tuple[str, ...]
    floors: tuple[str, ...]
    ceilings: tuple[str, ...]
    box_textures: tuple[str, ...]
    pictures: tuple[str, ...]
    meshes: dict[str, tuple[float, float]]
    """Mesh name -> (min, max) height in metres."""
    box_colors: tuple[str, ...]


@dataclass(frozen=True)
class RoomSpec:
    min_x: float
    max_x: float
    min_z: float
    max_z: float
    wall_tex: str
    floor_tex: str
    ceil_tex: str


@dataclass(frozen=True)
class DoorSpec:
    """A doorway between rooms ``a`` and ``b`` on the wall line ``axis = value``.

    ``axis`` is ``"x"`` for a wall at constant x (the door spans ``lo..hi`` in z) and
    ``"z"`` for a wall at constant z (the door spans ``lo..hi`` in x).
    """

    a: int
    b: int
    axis: str
    value: float
    lo: float
    hi: float
    height: float

    @property
    def center(self) -> tuple[float, float]:
        mid = (self.lo + self.hi) / 2
        return (self.value, mid) if self.axis == "x" else (mid, self.value)


@dataclass(frozen=True)
class ObjectSpec:
    """A collidable object: ``kind`` is ``mesh``, ``box`` (coloured) or ``tbox`` (textured)."""

    kind: str
    name: str
    """Mesh name, box colour or box texture."""
    x: float
    z: float
    dir: float
    size: tuple[float, float, float]
    """(sx, height, sz); meshes use only the height."""
    radius: float
    room: int


@dataclass(frozen=True)
class PictureSpec:
    """A picture on a wall (MiniWorld ImageFrame, collision radius 0)."""

    tex: str
    x: float
    y: float
    z: float
    dir: float
    width: float


@dataclass(frozen=True)
class HouseSpec:
    dataset: str
    split: str
    index: int
    wall_height: float
    rooms: tuple[RoomSpec, ...]
    doors: tuple[DoorSpec, ...]
    objects: tuple[ObjectSpec, ...] = ()
    pictures: tuple[PictureSpec, ...] = field(default=())

    @property
    def scene_id(self) -> str:
        return scene_id(self.dataset, self.split, self.index)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(min_x, max_x, min_z, max_z) of the footprint."""
        return (
            min(r.min_x for r in self.rooms),
            max(r.max_x for r in self.rooms),
            min(r.min_z for r in self.rooms),
            max(r.max_z for r in self.rooms),
        )


def scene_id(dataset_name: str, split: str, index: int) -> str:
    """``houses/train/007``: the scene's id in episode files."""
    return f"{dataset_name}/{split}/{index:03d}"


def parse_scene_id(sid: str) -> tuple[str, str, int]:
    """Inverse of :func:`scene_id`."""
    name, split, index = sid.rsplit("/", 2)
    return name, split, int(index)
