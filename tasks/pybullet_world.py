"""pybullet rendering of a :class:`tasks.house_specs.HouseSpec`: the second renderer.

``houses-pybullet/val`` (``tasks/houses.py``) is the ``houses`` val split drawn by pybullet
instead of MiniWorld: the same scenes, episodes, poses, collisions and camera, other
pixels (shading, lighting, texture sampling and mesh rasterisation are pybullet's). It
separates "learned the scene" from "learned the renderer", a visual domain shift that the
other cross-domain splits do not isolate.

:class:`PybulletHouseWorld` keeps a MiniWorld :class:`tasks.world.HouseWorld` for the
agent's pose, moves and collisions (so dynamics are identical by construction, and its
camera vectors are MiniWorld's own) and renders every view with pybullet in a DIRECT
client. The geometry is the spec's: each room's floor, ceiling and wall parts (doorway
openings and the lintels above them as MiniWorld builds them) are textured meshes whose
texture coordinates repeat at MiniWorld's density (512 texels per metre); boxes and
textured boxes are pybullet boxes; MiniWorld's OBJ meshes are loaded from MiniWorld's own
parsed vertex lists (one pybullet mesh per material); pictures are a black frame with the
picture quad in front. Renderer: pybullet's TinyRenderer (CPU, headless everywhere; the
EGL plugin crashes on meshes given as vertex arrays, docs/reference.md §7).
``tests/tasks/test_pybullet_world.py`` checks pybullet's depth against the spec's walls at
several HFOVs, that one pose looks alike in both renderers, and identical dynamics.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np

from tasks.house_specs import HouseSpec

TEX_DENSITY = 512.0
"""MiniWorld's texels per metre (``miniworld.miniworld.TEX_DENSITY``)."""
NEAR, FAR = 0.04, 100.0
"""MiniWorld's clip planes (``MiniWorldEnv.render_obs``)."""
WALL_INSET = 0.004
"""Each room's walls are drawn this far inside the room, so the two sides of a shared wall
keep their rooms' own textures."""
LIGHT = dict(
    lightDirection=[0.3, 1.0, 0.5],
    lightColor=[1.0, 1.0, 1.0],
    lightAmbientCoeff=0.55,
    lightDiffuseCoeff=0.45,
    lightSpecularCoeff=0.05,
    shadow=0,
)
"""Lighting of every view: a directional light from above (MiniWorld: a point light above
the house's centre, ambient 0.45)."""


def _quad(p0, p1, p2, p3, uv, normal):
    """Two triangles (both windings: pybullet meshes are single-sided) of one quad."""
    return [p0, p1, p2, p3], [0, 1, 2, 0, 2, 3, 0, 2, 1, 0, 3, 2], uv, [normal] * 4


class PybulletHouseWorld:
    """A MiniWorld world for pose and collisions whose views are rendered by pybullet.

    It has the interface the tasks use of :class:`tasks.world.HouseWorld` (``load``,
    ``set_pose``, ``move_agent``, ``turn_agent``, ``collides``, ``render_view``,
    ``agent``, ``close``); other attributes are the MiniWorld world's.
    """

    def __init__(self, resolution: int):
        import pybullet

        from tasks.world import make_world

        self._p = pybullet
        self._mw = make_world(resolution)
        self.resolution = int(resolution)
        self._client = pybullet.connect(pybullet.DIRECT)
        self._spec: HouseSpec | None = None
        self._textures: dict[str, int] = {}

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._mw, name)

    # --- scene ------------------------------------------------------------------------
    def load(self, spec: HouseSpec, pos: Sequence[float], direction: float) -> None:
        self._mw.load(spec, pos, direction)
        if spec is not self._spec and spec != self._spec:
            self._p.resetSimulation(physicsClientId=self._client)
            self._textures = {}
            self._spec = spec
            self._build(spec)

    def _texture(self, path: str) -> tuple[int, int, int]:
        """(pybullet texture id, width, height) of an image file."""
        if path not in self._textures:
            from PIL import Image

            with Image.open(path) as img:
                w, h = img.size
            tid = self._p.loadTexture(path, physicsClientId=self._client)
            self._textures[path] = (tid, w, h)
        return self._textures[path]

    def _mesh_body(
        self,
        verts,
        indices,
        uvs,
        normals,
        pos=(0, 0, 0),
        yaw=0.0,
        scale=1.0,
        rgba=(1, 1, 1, 1),
        texture: str | None = None,
    ) -> None:
        p, c = self._p, self._client
        shape = p.createVisualShape(
            p.GEOM_MESH,
            vertices=[list(map(float, v)) for v in verts],
            indices=[int(i) for i in indices],
            uvs=[list(map(float, u)) for u in uvs],
            normals=[list(map(float, n)) for n in normals],
            meshScale=[scale] * 3,
            physicsClientId=c,
        )
        self._body(shape, pos, yaw, rgba, texture)

    def _box(self, size, pos, yaw, rgba, texture: str | None = None) -> None:
        p = self._p
        shape = p.createVisualShape(
            p.GEOM_BOX, halfExtents=[s / 2 for s in size], physicsClientId=self._client
        )
        self._body(shape, pos, yaw, rgba, texture)

    def _body(self, shape: int, pos, yaw: float, rgba, texture: str | None) -> None:
        """A static body of visual ``shape`` at ``pos``, turned ``yaw`` about +y."""
        p, c = self._p, self._client
        body = p.createMultiBody(
            0,
            -1,
            shape,
            basePosition=list(pos),
            baseOrientation=p.getQuaternionFromEuler([0, yaw, 0]),
            physicsClientId=c,
        )
        kw = {"textureUniqueId": self._texture(texture)[0]} if texture else {}
        p.changeVisualShape(body, -1, rgbaColor=list(rgba), physicsClientId=c, **kw)

    def _build(self, spec: HouseSpec) -> None:
        from tasks.world import texture_path

        for idx, r in enumerate(spec.rooms):
            h = spec.wall_height
            for y, tex, up in ((0.0, r.floor_tex, 1.0), (h, r.ceil_tex, -1.0)):
                path = texture_path(tex)
                _, tw, th = self._texture(path)
                corners = [
                    (r.min_x, r.min_z),
                    (r.max_x, r.min_z),
                    (r.max_x, r.max_z),
                    (r.min_x, r.max_z),
                ]
                uv = [(x * TEX_DENSITY / tw, z * TEX_DENSITY / th) for x, z in corners]
                self._mesh_body(
                    *_quad(*[(x, y, z) for x, z in corners], uv, (0, up, 0)), texture=path
                )
            path = texture_path(r.wall_tex)
            _, tw, th = self._texture(path)
            for axis, value, lo, hi, inward in _room_sides(r):
                holes = sorted(
                    (d.lo, d.hi, d.height)
                    for d in spec.doors
                    if idx in (d.a, d.b) and d.axis == axis and abs(d.value - value) < 1e-6
                )
                parts, start = [], lo
                for h_lo, h_hi, d_h in holes:
                    if h_lo > start:
                        parts.append((start, h_lo, 0.0))
                    parts.append((h_lo, h_hi, d_h))  # the lintel above the doorway
                    start = max(start, h_hi)
                if hi > start:
                    parts.append((start, hi, 0.0))
                v = value + inward * WALL_INSET
                for a, b, y0 in parts:
                    if y0 >= h:
                        continue
                    pts = (
                        [(v, y0, a), (v, y0, b), (v, h, b), (v, h, a)]
                        if axis == "x"
                        else [(a, y0, v), (b, y0, v), (b, h, v), (a, h, v)]
                    )
                    uv = [
                        (t * TEX_DENSITY / tw, y * TEX_DENSITY / th)
                        for t, y in ((a, y0), (b, y0), (b, h), (a, h))
                    ]
                    n = (inward, 0, 0) if axis == "x" else (0, 0, inward)
                    self._mesh_body(*_quad(*pts, uv, n), texture=path)
        for o in spec.objects:
            self._object(o)
        for pic in spec.pictures:
            self._picture(pic)

    def _object(self, o) -> None:
        from miniworld.entity import COLORS

        from tasks.world import texture_path

        if o.kind == "box":
            rgba = (*COLORS[o.name], 1.0)
            self._box(o.size, (o.x, o.size[1] / 2, o.z), o.dir, rgba)
        elif o.kind == "tbox":
            self._box(o.size, (o.x, o.size[1] / 2, o.z), o.dir, (1, 1, 1, 1), texture_path(o.name))
        else:
            mesh, chunks = _mesh_chunks(o.name)
            scale = o.size[1] / float(mesh.max_coords[1])
            for verts, uvs, normals, color, tex in chunks:
                idx = np.arange(len(verts)).reshape(-1, 3)
                both = np.concatenate([idx, idx[:, ::-1]]).ravel()
                self._mesh_body(
                    verts, both, uvs, normals, (o.x, 0.0, o.z), o.dir, scale, (*color, 1.0), tex
                )

    def _picture(self, pic) -> None:
        from tasks.world import texture_path

        path = texture_path(pic.tex)
        _, tw, th = self._texture(path)
        w, h, depth = pic.width, pic.width * th / tw, 0.05
        c, s = math.cos(pic.dir), math.sin(pic.dir)
        # MiniWorld's frame: local +x (the facing direction) is (cos dir, -sin dir) in (x, z).
        centre = (pic.x + c * depth / 2, pic.y, pic.z - s * depth / 2)
        self._box((depth, h, w), centre, pic.dir, (0, 0, 0, 1))
        fx, fz = pic.x + c * (depth + 0.002), pic.z - s * (depth + 0.002)
        lz = (s * w / 2, c * w / 2)  # local +z in (x, z), half width

        def at(side: float, y: float):
            return (fx + side * lz[0], pic.y + y, fz + side * lz[1])

        quad = _quad(
            at(-1, h / 2),
            at(1, h / 2),
            at(1, -h / 2),
            at(-1, -h / 2),
            [(1, 1), (0, 1), (0, 0), (1, 0)],
            (c, 0, -s),
        )
        self._mesh_body(*quad, texture=path)

    # --- views ------------------------------------------------------------------------
    def _camera(self, pos, direction, height, pitch, hfov):
        agent = self._mw.agent
        saved = (agent.pos, agent.dir, agent.cam_height, agent.cam_pitch)
        if pos is not None:
            agent.pos = np.array([pos[0], 0.0, pos[1]])
        if direction is not None:
            agent.dir = float(direction)
        agent.cam_height, agent.cam_pitch = height, pitch
        try:
            eye, look = np.array(agent.cam_pos), np.array(agent.cam_dir)
        finally:
            agent.pos, agent.dir, agent.cam_height, agent.cam_pitch = saved
        p = self._p
        view = p.computeViewMatrix(eye.tolist(), (eye + look).tolist(), [0, 1, 0])
        proj = p.computeProjectionMatrixFOV(hfov, 1.0, NEAR, FAR)
        return view, proj

    def _image(self, pos, direction, height, pitch, hfov):
        view, proj = self._camera(pos, direction, height, pitch, hfov)
        r = self.resolution
        _, _, rgb, depth, _ = self._p.getCameraImage(
            r,
            r,
            view,
            proj,
            renderer=self._p.ER_TINY_RENDERER,
            physicsClientId=self._client,
            **LIGHT,
        )
        return np.asarray(rgb, dtype=np.uint8).reshape(r, r, 4), np.asarray(depth).reshape(r, r)

    def render_view(self, pos=None, direction=None, *, height=None, pitch=0.0, hfov=None):
        """An RGB image (H, W, 3), as :meth:`tasks.world.HouseWorld.render_view`."""
        from tasks.world import CAMERA_HEIGHT, HFOV

        rgba, _ = self._image(pos, direction, height or CAMERA_HEIGHT, pitch, hfov or HFOV)
        return np.ascontiguousarray(rgba[..., :3])

    def render_depth_view(self, pos=None, direction=None, *, height=None, pitch=0.0, hfov=None):
        """Depth (H, W) in metres along the view axis (MiniWorld's ``render_depth``)."""
        from tasks.world import CAMERA_HEIGHT, HFOV

        _, buf = self._image(pos, direction, height or CAMERA_HEIGHT, pitch, hfov or HFOV)
        return FAR * NEAR / (FAR - (FAR - NEAR) * buf)

    def close(self) -> None:
        if self._client is not None:
            self._p.disconnect(physicsClientId=self._client)
            self._client = None
        self._mw.close()


def _room_sides(r):
    """(axis, value, lo, hi, inward sign) of a room's 4 walls."""
    return (
        ("x", r.max_x, r.min_z, r.max_z, -1.0),
        ("x", r.min_x, r.min_z, r.max_z, 1.0),
        ("z", r.min_z, r.min_x, r.max_x, 1.0),
        ("z", r.max_z, r.min_x, r.max_x, -1.0),
    )


_MESHES: dict[str, tuple] = {}


def _mesh_chunks(name: str):
    """MiniWorld's parsed mesh ``name`` (its GL vertex lists, read back) as one (verts,
    uvs, normals, colour, texture file) per material, in MiniWorld's chunk order."""
    if name not in _MESHES:
        from miniworld.objmesh import ObjMesh
        from miniworld.utils import get_file_path

        mesh = ObjMesh.get(name)
        obj_path = get_file_path("meshes", name, "obj")
        materials = mesh._load_mtl(obj_path)
        used, current = set(), ""
        with open(obj_path) as f:
            for line in f:
                if line.startswith("usemtl"):
                    # MiniWorld's rule: a name the .mtl lacks is the default material ""
                    # (white, with meshes/<name>.png as its texture when there is one).
                    words = line.split()
                    current = words[1] if len(words) > 1 and words[1] in materials else ""
                elif line.startswith("f "):
                    used.add(current)
        chunks = []
        for mtl, vlist in zip(sorted(used), mesh.vlists, strict=True):
            verts = np.asarray(vlist.vertices, dtype=np.float64).reshape(-1, 3)
            uvs = np.asarray(vlist.tex_coords, dtype=np.float64).reshape(-1, 2)
            normals = np.asarray(vlist.normals, dtype=np.float64).reshape(-1, 3)
            color = tuple(float(c) for c in np.asarray(vlist.colors).reshape(-1, 3)[0])
            tex = materials.get(mtl, {}).get("map_Kd")
            tex = tex if tex and os.path.exists(tex) else None
            chunks.append((verts, uvs, normals, color, tex))
        _MESHES[name] = (mesh, chunks)
    return _MESHES[name]
