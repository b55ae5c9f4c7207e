"""MiniWorld rendering of a :class:`tasks.house_specs.HouseSpec`.

Importing this module opens no window; :class:`HouseWorld` does (one hidden pyglet
window, i.e. one OpenGL context on an EGL device, per instance). It checks for EGL first
(``benchmark.core.graphics.require_egl``) so a machine without it gets one line naming
``scripts/setup-system.sh``. Every texture is registered under an explicit file path
(``Texture.tex_paths``, docs/reference.md §7): MiniWorld's own lookup picks a file by name
pattern only, and cannot load the portraits or our generated textures.
"""

from __future__ import annotations

import contextlib
import copy
import io
import math
import os
import sys
from collections.abc import Sequence

import numpy as np

from benchmark.core.graphics import require_egl
from benchmark.core.seeding import rng
from tasks.geometry import AGENT_RADIUS
from tasks.house_specs import HouseSpec
from tasks.houses import data_dir, miniworld_dir
from tasks.nav_actions import FORWARD_STEP, TURN_STEP

CAMERA_HEIGHT = 1.25
"""Camera height (m): habitat's default sensor position, used by ZER and FGPrompt
(docs/reference.md §2)."""
HFOV = 90.0
"""Horizontal field of view (deg) of a square image (docs/reference.md §1)."""

_mw = None  # the miniworld modules, imported on first use (they need the headless flag)


def _miniworld():
    global _mw
    if _mw is None:
        require_egl()
        import pyglet

        # before miniworld imports pyglet.gl (docs/reference.md §7)
        pyglet.options["headless"] = True
        from miniworld import entity, miniworld, opengl, params

        # pyglet 1.5 converts RGB(A) rows to the requested layout with a per-pixel regular
        # expression (~0.25 s per 256 px texture, ~10 s for a furnished house); decode
        # with PIL and upload the bytes directly instead, same GL calls as MiniWorld's.
        opengl.Texture.load = classmethod(_fast_texture_load)
        _mw = (entity, miniworld, opengl, params)
    return _mw


def _fast_texture_load(cls, tex_path: str):
    """Drop-in for ``miniworld.opengl.Texture.load`` (same texture, faster decoding)."""
    import pyglet
    from PIL import Image
    from pyglet import gl

    img = Image.open(tex_path).convert("RGBA").transpose(Image.Transpose.FLIP_TOP_BOTTOM)
    data = img.tobytes()
    tex = pyglet.image.ImageData(img.width, img.height, "RGBA", data, pitch=img.width * 4)
    tex = tex.get_texture()
    gl.glEnable(tex.target)
    gl.glBindTexture(tex.target, tex.id)
    buf = (gl.GLubyte * len(data)).from_buffer_copy(data)
    gl.glTexImage2D(
        gl.GL_TEXTURE_2D,
        0,
        gl.GL_RGB,
        img.width,
        img.height,
        0,
        gl.GL_RGBA,
        gl.GL_UNSIGNED_BYTE,
        buf,
    )
    gl.glHint(gl.GL_GENERATE_MIPMAP_HINT, gl.GL_NICEST)
    gl.glGenerateMipmap(gl.GL_TEXTURE_2D)
    gl.glTexParameteri(gl.GL_TEXTURE_2D, gl.GL_TEXTURE_MAG_FILTER, gl.GL_LINEAR)
    gl.glTexParameteri(gl.GL_TEXTURE_2D, gl.GL_TEXTURE_MIN_FILTER, gl.GL_LINEAR_MIPMAP_LINEAR)
    gl.glBindTexture(gl.GL_TEXTURE_2D, 0)
    return tex


def texture_path(name: str, max_side: int = 256) -> str:
    """File of a bank texture: a MiniWorld stem, ``portraits/<name>`` or ``gen:<name>``.

    Returns a cached RGBA copy at most ``max_side`` pixels wide: pyglet converts RGB to
    RGBA with a per-pixel regular expression (~0.25 s per portrait), RGBA loads directly.
    """
    if name.startswith("gen:"):
        return generated_texture(name[4:])
    from PIL import Image

    path = os.path.join(data_dir(), "cache", "textures", name.replace("/", "_") + ".png")
    if not os.path.exists(path):
        img = Image.open(os.path.join(miniworld_dir(), "textures", f"{name}.png")).convert("RGBA")
        img.thumbnail((max_side, max_side))
        _save_atomic(img, path)
    return path


def _save_atomic(img, path: str) -> None:
    """Write a PIL image via a temporary file: parallel workers may write the same one."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp"
    img.save(tmp, format="PNG")
    os.replace(tmp, path)


def generated_texture(name: str, size: int = 128) -> str:
    """A procedural texture (stripes, checks or blobs in a random palette), cached as PNG."""
    from PIL import Image

    folder = os.path.join(data_dir(), "cache", "textures")
    path = os.path.join(folder, f"gen_{name}.png")
    if os.path.exists(path):
        return path
    g = rng("texture", name)
    palette = g.integers(30, 230, size=(3, 3))
    yy, xx = np.mgrid[0:size, 0:size] / size
    kind = int(g.integers(3))
    if kind == 0:
        freq, angle = g.uniform(3, 9), g.uniform(0, math.pi)
        idx = np.sin(2 * math.pi * freq * (xx * math.cos(angle) + yy * math.sin(angle))) > 0
        idx = idx.astype(int) + (np.sin(2 * math.pi * 2 * freq * yy) > 0.7)
    elif kind == 1:
        n = int(g.integers(3, 9))
        idx = ((xx * n).astype(int) + (yy * n).astype(int)) % 2 + (
            (xx * 2 * n).astype(int) % 3 == 0
        )
    else:
        centers = g.uniform(0, 1, size=(12, 2))
        d = np.min(np.hypot(xx[..., None] - centers[:, 0], yy[..., None] - centers[:, 1]), -1)
        idx = np.digitize(d, [0.08, 0.16])
    img = palette[np.clip(idx, 0, 2)].astype(np.uint8)
    img = np.clip(img + g.normal(0, 6, size=img.shape), 0, 255).astype(np.uint8)
    _save_atomic(Image.fromarray(img).convert("RGBA"), path)
    return path


def _tex(name: str) -> str:
    """Register ``name`` with MiniWorld under a unique key and return the key."""
    opengl = _miniworld()[2]
    key = "fgb_" + name.replace("/", "_").replace(":", "_")
    if key not in opengl.Texture.tex_paths:
        opengl.Texture.tex_paths[key] = [texture_path(name)]
    return key


def _textured_box_class():
    entity, _, opengl, _ = _miniworld()
    from pyglet import gl

    class TexturedBox(entity.Entity):
        """A static box whose six faces carry a texture (MiniWorld has only plain boxes)."""

        def __init__(self, tex_name: str, size: Sequence[float]):
            super().__init__()
            self.tex = opengl.Texture.get(tex_name)
            self.size = np.asarray(size, dtype=float)
            self.radius = math.hypot(self.size[0], self.size[2]) / 2
            self.height = self.size[1]

        @property
        def is_static(self) -> bool:
            return True

        def render(self) -> None:
            sx, sy, sz = self.size / 2
            gl.glPushMatrix()
            gl.glTranslatef(*self.pos)
            gl.glRotatef(self.dir * 180 / math.pi, 0, 1, 0)
            gl.glColor3f(1, 1, 1)
            gl.glEnable(gl.GL_TEXTURE_2D)
            self.tex.bind()
            gl.glBegin(gl.GL_QUADS)
            h = 2 * sy
            for normal, quad in (
                ((0, 0, 1), ((sx, h, sz), (-sx, h, sz), (-sx, 0, sz), (sx, 0, sz))),
                ((0, 0, -1), ((-sx, h, -sz), (sx, h, -sz), (sx, 0, -sz), (-sx, 0, -sz))),
                ((-1, 0, 0), ((-sx, h, sz), (-sx, h, -sz), (-sx, 0, -sz), (-sx, 0, sz))),
                ((1, 0, 0), ((sx, h, -sz), (sx, h, sz), (sx, 0, sz), (sx, 0, -sz))),
                ((0, 1, 0), ((sx, h, sz), (sx, h, -sz), (-sx, h, -sz), (-sx, h, sz))),
            ):
                gl.glNormal3f(*normal)
                for (u, v), vert in zip(((1, 1), (0, 1), (0, 0), (1, 0)), quad, strict=True):
                    gl.glTexCoord2f(u, v)
                    gl.glVertex3f(*vert)
            gl.glEnd()
            gl.glPopMatrix()

    return TexturedBox


def make_world(resolution: int):
    """A :class:`HouseWorld` rendering ``resolution`` x ``resolution`` images."""
    _, miniworld, _, params = _miniworld()
    entity = _mw[0]
    textured_box = _textured_box_class()

    class HouseWorld(miniworld.MiniWorldEnv):
        """MiniWorld env whose world is a HouseSpec; used as a renderer + collision model.

        The suite's task classes drive it through :meth:`load`, ``move_agent``,
        ``turn_agent`` and :meth:`render_view`, not through MiniWorld's own ``step``.
        """

        def __init__(self) -> None:
            self._spec: HouseSpec | None = None
            self._start = ((0.5, 0.5), 0.0)
            self._params = copy.deepcopy(params.DEFAULT_PARAMS)
            # No domain randomisation: all values are the defaults set here.
            self._params.set("forward_step", FORWARD_STEP)
            self._params.set("forward_drift", 0.0)
            self._params.set("turn_step", TURN_STEP)
            self._params.set("sky_color", [0.0, 0.0, 0.0])
            self._params.set("light_ambient", [0.45, 0.45, 0.45])
            # MiniWorld prints "Falling back to num_samples=4" for each of its frame buffers
            # where the driver (llvmpipe) offers fewer MSAA samples than it asks; an env is
            # built per split and worker, so the line would cut into every progress bar. It
            # is dropped; anything else MiniWorld prints here (e.g. a fallback to no
            # multisampling, which changes the pixels) goes to stderr.
            printed = io.StringIO()
            with contextlib.redirect_stdout(printed):
                super().__init__(
                    max_episode_steps=10**9,
                    obs_width=resolution,
                    obs_height=resolution,
                    window_width=64,
                    window_height=64,
                    params=self._params,
                )
            for line in printed.getvalue().splitlines():
                if not line.startswith("Falling back to num_samples="):
                    print(line, file=sys.stderr)

        # MiniWorld compiles the static scene into display list 1 of the process's one GL
        # context: with several worlds in one process (a lockstep recorder's envs) each
        # would draw the scene built last. Each HouseWorld compiles and calls its own list.
        def _render_static(self) -> None:
            with self._own_display_list():
                super()._render_static()

        def _render_world(self, frame_buffer, render_agent):
            with self._own_display_list():
                return super()._render_world(frame_buffer, render_agent)

        @contextlib.contextmanager
        def _own_display_list(self):
            import pyglet.gl as gl

            mod = sys.modules[miniworld.MiniWorldEnv.__module__]
            if getattr(self, "_display_list", None) is None:
                own = int(gl.glGenLists(1))
                if own == 1:  # leave list 1 to MiniWorld's own envs
                    own = int(gl.glGenLists(1))
                self._display_list = own
            own, saved = self._display_list, (mod.glDeleteLists, mod.glNewList, mod.glCallList)
            try:  # (one thread renders; the swap is not thread-safe)
                mod.glDeleteLists = lambda _list, count: saved[0](own, count)
                mod.glNewList = lambda _list, mode: saved[1](own, mode)
                mod.glCallList = lambda _list: saved[2](own)
                yield
            finally:
                mod.glDeleteLists, mod.glNewList, mod.glCallList = saved

        def close(self) -> None:
            if getattr(self, "_display_list", None) is not None:  # free this world's list
                import pyglet.gl as gl

                if getattr(self, "shadow_window", None) is not None:
                    self.shadow_window.switch_to()
                gl.glDeleteLists(self._display_list, 1)
                self._display_list = None
            super().close()

        def load(self, spec: HouseSpec, pos: Sequence[float], direction: float) -> None:
            """Build ``spec`` (if not already built) and put the agent at (x, z), dir."""
            if spec is not self._spec and spec != self._spec:
                self._spec, self._start = spec, ((pos[0], pos[1]), direction)
                self.reset()
            self.set_pose(pos, direction)

        def set_pose(self, pos: Sequence[float], direction: float) -> None:
            self.agent.pos = np.array([pos[0], 0.0, pos[1]])
            self.agent.dir = float(direction)

        def _gen_world(self) -> None:
            spec = self._spec
            if spec is None:  # MiniWorldEnv.__init__ resets once before any house is set
                self.add_rect_room(0, 1, 0, 1)
                self.place_agent(pos=np.array([0.5, 0, 0.5]), dir=0.0)
                return
            min_x, max_x, min_z, max_z = spec.bounds
            self._params.set("light_pos", [(min_x + max_x) / 2, 5.0, (min_z + max_z) / 2])
            rooms = [
                self.add_rect_room(
                    r.min_x,
                    r.max_x,
                    r.min_z,
                    r.max_z,
                    wall_height=spec.wall_height,
                    wall_tex=_tex(r.wall_tex),
                    floor_tex=_tex(r.floor_tex),
                    ceil_tex=_tex(r.ceil_tex),
                )
                for r in spec.rooms
            ]
            for d in spec.doors:
                span = (
                    {"min_z": d.lo, "max_z": d.hi}
                    if d.axis == "x"
                    else {"min_x": d.lo, "max_x": d.hi}
                )
                self.connect_rooms(rooms[d.a], rooms[d.b], max_y=d.height, **span)
            self._object_ents = []
            for o in spec.objects:
                if o.kind == "mesh":
                    ent = entity.MeshEnt(mesh_name=o.name, height=o.size[1], static=True)
                elif o.kind == "box":
                    ent = entity.Box(color=o.name, size=list(o.size))
                else:
                    ent = textured_box(_tex(o.name), o.size)
                self.place_entity(ent, pos=np.array([o.x, 0.0, o.z]), dir=o.dir)
                self._object_ents.append(ent)
            for p in spec.pictures:
                frame = entity.ImageFrame(
                    pos=[p.x, p.y, p.z], dir=p.dir, tex_name=_tex(p.tex), width=p.width
                )
                self.entities.append(frame)
            (x, z), direction = self._start
            self.place_agent(pos=np.array([x, 0.0, z]), dir=direction)
            self.agent.radius = AGENT_RADIUS
            self.agent.cam_height = CAMERA_HEIGHT
            self.agent.cam_fov_y = HFOV

        def render_view(
            self,
            pos: Sequence[float] | None = None,
            direction: float | None = None,
            *,
            height: float = CAMERA_HEIGHT,
            pitch: float = 0.0,
            hfov: float = HFOV,
        ) -> np.ndarray:
            """An RGB image (H, W, 3) from a camera at (x, z) and yaw; agent pose unchanged.

            For a square image the vertical FOV equals the horizontal one, so MiniWorld's
            ``cam_fov_y`` is the HFOV (docs/reference.md §7).
            """
            agent = self.agent
            saved = (agent.pos, agent.dir, agent.cam_height, agent.cam_pitch, agent.cam_fov_y)
            if pos is not None:
                agent.pos = np.array([pos[0], 0.0, pos[1]])
            if direction is not None:
                agent.dir = float(direction)
            agent.cam_height, agent.cam_pitch, agent.cam_fov_y = height, pitch, hfov
            try:
                img = np.array(self.render_obs(), dtype=np.uint8, copy=True)
            finally:
                agent.pos, agent.dir, agent.cam_height, agent.cam_pitch, agent.cam_fov_y = saved
            return img

        def masked_views(
            self, hide: Sequence, cameras: Sequence[dict], threshold: int = 12
        ) -> list[tuple[np.ndarray, np.ndarray]]:
            """(image, mask) per camera: ``mask`` (H, W) bool marks the pixels where the
            entities ``hide`` are visible (occlusion included).

            Each camera is a dict of :meth:`render_view`'s arguments (``pos``,
            ``direction``, ``height``, ``pitch``, ``hfov``). The mask is the difference
            between the view as it is and the view with those entities removed (the
            static display list is rebuilt without them, then restored): a pixel belongs
            to them when any channel changes by more than ``threshold``.
            """
            shown = [self.render_view(**cam) for cam in cameras]
            kept = list(self.entities)
            gone = {id(e) for e in hide}
            self.entities = [e for e in kept if id(e) not in gone]
            try:
                self._render_static()
                hidden = [self.render_view(**cam) for cam in cameras]
            finally:
                self.entities = kept
                self._render_static()
            out = []
            for img, bare in zip(shown, hidden, strict=True):
                diff = np.abs(img.astype(np.int16) - bare.astype(np.int16)).max(axis=-1)
                out.append((img, diff > threshold))
            return out

        def instance_views(self, index: int, cameras: Sequence[dict]):
            """:meth:`masked_views` of object ``index`` of the house spec (instance
            ImageNav measures a goal image's frame coverage with it)."""
            return self.masked_views([self._object_ents[index]], cameras)

        def foreground_views(self, cameras: Sequence[dict]):
            """:meth:`masked_views` of every object and picture: what is not background
            (walls, floors, ceilings), as the paper's supp. Table 6 segments its goals."""
            return self.masked_views([e for e in self.entities if e is not self.agent], cameras)

        def collides(self, pos: Sequence[float]) -> bool:
            """MiniWorld's own collision test for the agent's circle at (x, z)."""
            return bool(self.intersect(self.agent, np.array([pos[0], 0.0, pos[1]]), AGENT_RADIUS))

        def collides_many(self, points: np.ndarray) -> np.ndarray:
            """:meth:`collides` of each (x, z) row of ``points``, in one numpy pass:
            MiniWorld's ``intersect`` (circle against wall segments, then against every
            other entity's circle), the same arithmetic vectorised over the points. The
            oracle tests its 12 headings a step with it (per point it was a quarter of a
            DAgger rollout's time)."""
            pts = np.zeros((len(points), 1, 3))
            pts[:, 0, 0], pts[:, 0, 2] = points[:, 0], points[:, 1]
            a, b = self.wall_segs[:, 0, :], self.wall_segs[:, 1, :]  # (M, 3)
            ab = b - a
            proj = np.clip(np.sum((pts - a) * ab, axis=2) / np.sum(ab * ab, axis=1), 0, 1)
            closest = a + proj[:, :, None] * ab  # (N, M, 3)
            hit = np.any(np.linalg.norm(closest - pts, axis=2) < AGENT_RADIUS, axis=1)
            others = [e for e in self.entities if e is not self.agent]
            if others:
                pos = np.array([[e.pos[0], 0.0, e.pos[2]] for e in others])  # (E, 3)
                reach = AGENT_RADIUS + np.array([e.radius for e in others])
                hit |= np.any(np.linalg.norm(pos - pts, axis=2) < reach, axis=1)
            return hit

    return HouseWorld()
