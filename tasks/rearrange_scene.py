"""The ManiSkill3 scene of the tabletop rearrangement task (``tasks/rearrange.py``).

:class:`FGBenchRearrangeEnv` (``@register_env("FGBench-Rearrange-v0")``) is a ManiSkill
task: Panda arm, table, a pool of primitive objects, one fixed camera; low-level physics.
The decision-level gymnasium env the suite's agents use wraps it (``tasks.rearrange``).
Layouts (:func:`sample_layout`) are fixed by ``(split, index, seed)`` through
:func:`benchmark.core.seeding.rng`; the cell grid (:data:`CELLS`) is shared with the
decision env's action encoding.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from benchmark.core.errors import UnknownNameError
from benchmark.core.graphics import configure_vulkan_icd
from benchmark.core.seeding import rng
from tasks import rearrange_metrics as metrics
from tasks.configs import MOVED, SPLITS

# A missing asset then raises (the download fails offline) instead of waiting on stdin,
# and SAPIEN's Vulkan loader is pointed at lavapipe before SAPIEN first loads it.
os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
configure_vulkan_icd()

import sapien  # noqa: E402  (after the settings above)
import torch  # noqa: E402
from mani_skill.envs.sapien_env import BaseEnv  # noqa: E402
from mani_skill.sensors.camera import CameraConfig  # noqa: E402
from mani_skill.utils import sapien_utils  # noqa: E402
from mani_skill.utils.building import actors  # noqa: E402
from mani_skill.utils.registration import register_env  # noqa: E402
from mani_skill.utils.scene_builder.table import TableSceneBuilder  # noqa: E402
from mani_skill.utils.structs.pose import Pose  # noqa: E402
from mani_skill.utils.structs.types import SceneConfig, SimConfig  # noqa: E402

GRID_X = (-0.20, -0.11, -0.02, 0.07)
GRID_Y = (-0.18, -0.09, 0.0, 0.09, 0.18)
PITCH = 0.09
CELLS = np.array([(x, y) for x in GRID_X for y in GRID_Y])
NUM_CELLS = len(CELLS)
SHAPES = {
    "cube": (0.02, 0.02, 0.02),
    "cylinder": (0.02, 0.018, 0.018),
    "brick": (0.03, 0.015, 0.02),
}
"""Half extents in the object frame; cylinders lie along their x axis and are stood up."""
PALETTE = (
    (0.85, 0.10, 0.10),
    (0.10, 0.65, 0.15),
    (0.10, 0.25, 0.85),
    (0.95, 0.80, 0.10),
    (0.80, 0.15, 0.75),
    (0.10, 0.75, 0.80),
    (0.95, 0.95, 0.95),
    (0.12, 0.12, 0.12),
)
HOME_TCP = (-0.27, 0.0, 0.18)
"""Where decisions end: behind the grid, so neither arm nor held object hides a cell (the
camera looks from the far side), yet the held object is in view."""
_START_QPOS = (0.0, -0.55, 0.0, -2.55, 0.0, 2.0, np.pi / 4, 0.04, 0.04)  # TCP down, near home
_UPRIGHT = {"cylinder": (np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0)}  # x axis -> z (w, x, y, z)


def rest_height(shape: str) -> float:
    """Height of an object's centre when it stands on the table."""
    return SHAPES[shape][0] if shape == "cylinder" else SHAPES[shape][2]


def sample_layout(split: str, index: int, seed: int, num_objects: int = 5) -> dict[str, Any]:
    """The episode's objects, goal ("unshuffled") cells and shuffled start cells.

    Args:
        split: ``train``, ``val`` or ``val-hard`` (same shapes and colours, disjoint random
            streams; ``val-hard`` moves 4-5 objects instead of 1-3: :data:`MOVED`).
        index: episode index within the split.
        seed: the evaluation seed (a third part of the episode's identity).
        num_objects: objects on the table (at most one per cell and colour).

    Returns:
        ``shapes``/``colours`` per object, ``goal_cells``, ``start_cells`` (equal to the
        goal cell for objects in place), ``start_xy`` (jittered centres) and ``misplaced``.
    """
    if split not in SPLITS:
        raise UnknownNameError("split", split, SPLITS, where="for task rearrange")
    r = rng("rearrange", split, index, seed)
    shapes = [list(SHAPES)[k] for k in r.integers(0, len(SHAPES), num_objects)]
    colours = r.choice(len(PALETTE), num_objects, replace=False).tolist()
    goal_cells = r.choice(NUM_CELLS, num_objects, replace=False).tolist()
    lo, hi = MOVED[split]
    count = int(r.integers(min(lo, num_objects), min(hi, num_objects) + 1))
    moved = sorted(r.choice(num_objects, count, False))
    # Shuffled objects go to cells that are nobody's goal, so that every move is possible
    # at once (no swap cycles needing a buffer cell).
    free = [c for c in range(NUM_CELLS) if c not in goal_cells]
    start_cells = list(goal_cells)
    for obj, cell in zip(moved, r.choice(free, len(moved), replace=False).tolist(), strict=True):
        start_cells[obj] = cell
    jitter = r.uniform(-0.01, 0.01, size=(num_objects, 2))
    start_xy = [
        (CELLS[c] + (jitter[k] if k in moved else 0.0)).tolist() for k, c in enumerate(start_cells)
    ]
    return dict(
        shapes=shapes,
        colours=colours,
        goal_cells=goal_cells,
        start_cells=start_cells,
        start_xy=start_xy,
        misplaced=[int(k) for k in moved],
    )


@register_env("FGBench-Rearrange-v0", max_episode_steps=5000)
class FGBenchRearrangeEnv(BaseEnv):
    """**Task Description:**
    Rearrange objects on a table with a Panda arm so that the table looks as in a goal
    ("unshuffled") image taken from a fixed camera. A pool of primitive objects (cubes,
    upright cylinders, bricks; 8 colours) is built once; each episode places
    ``num_objects`` of them on cells of a 4 x 5 grid in the goal layout, renders the goal
    image, then moves 1-3 of them to other cells. Decisions (pick/place at a cell) are
    executed by :class:`tasks.rearrange_control.CartesianController` (see RearrangeEnv).

    **Randomizations:**
    - the shape (same-shape distractors: 5 objects from 3 shapes) and distinct colours
    - the goal cells of the objects (all yaw 0; the arm starts at its home pose)
    - which 1-3 objects are shuffled, to which free non-goal cells, +-1 cm xy jitter

    **Success Conditions:**
    - every object's energy is 0, i.e. the 3D box IoU with its goal box is >= 0.5
      (ai2thor-rearrangement's criterion, :mod:`tasks.rearrange_metrics`)
    """

    SUPPORTED_ROBOTS = ["panda"]  # noqa: RUF012  (ManiSkill's own convention)

    def __init__(self, *args, resolution: int = 128, num_objects: int = 5, **kwargs):
        self.resolution, self.num_objects = int(resolution), int(num_objects)
        self.active: list[Any] = []
        self.layout: dict[str, Any] = {}
        self._poses: list[tuple[np.ndarray, np.ndarray]] | None = None
        self.home_tcp = np.array(HOME_TCP)
        self.home_qpos = _START_QPOS  # replaced by the joint angles reached at HOME_TCP
        super().__init__(*args, robot_uids="panda", **kwargs)

    @property
    def _default_sim_config(self):
        # 10 Hz control (10 physics steps each): a control step's IK and bookkeeping cost
        # more than its physics, and straight-line moves need no finer control.
        # Enhanced determinism: PhysX otherwise orders contact pairs by history (which pool
        # objects were used before), and a replayed episode could drift by a float.
        return SimConfig(
            sim_freq=100,
            control_freq=10,
            scene_config=SceneConfig(enable_enhanced_determinism=True),
        )

    @property
    def _default_sensor_configs(self):
        pose = sapien_utils.look_at(eye=[0.25, 0.0, 0.45], target=[-0.12, 0.0, 0.0])
        res = self.resolution
        return [CameraConfig("table_camera", pose, res, res, np.deg2rad(55), 0.01, 5.0)]

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=[-0.615, 0, 0]))

    def _load_scene(self, options: dict):
        self.table_scene = TableSceneBuilder(self, robot_init_qpos_noise=0.0)
        self.table_scene.build()
        # One actor per (shape, colour), built once: an episode moves the ones it uses
        # onto the table and parks the rest, which is far cheaper than a reconfigure.
        self.pool: dict[tuple[str, int], Any] = {}
        for shape, half in SHAPES.items():
            for c, rgb in enumerate(PALETTE):
                common = dict(
                    color=[*rgb, 1.0],
                    name=f"{shape}_{c}",
                    initial_pose=self._park_pose(len(self.pool)),
                )
                self.pool[(shape, c)] = (
                    actors.build_cylinder(self.scene, half[1], half[0], **common)
                    if shape == "cylinder"
                    else actors.build_box(self.scene, half, **common)
                )

    def _park_pose(self, k: int) -> sapien.Pose:
        # Resting on the floor (0.92 m below the table top), out of the camera's view, so
        # that a parked object does not fall and stays asleep.
        shape = list(SHAPES)[k // len(PALETTE)]
        z = -self.table_scene.table_height + rest_height(shape)
        q = _UPRIGHT.get(shape, (1.0, 0.0, 0.0, 0.0))
        return sapien.Pose(p=[2.0 + 0.1 * (k % 8), 1.0 + 0.1 * (k // 8), z], q=list(q))

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        self.table_scene.initialize(env_idx)
        qpos = torch.tensor([self.home_qpos], dtype=torch.float32)
        self.agent.robot.set_qpos(qpos)
        self.agent.robot.set_qvel(torch.zeros_like(qpos))
        layout = options.get("layout") or sample_layout(
            "train", 0, int(self._episode_seed[0]), self.num_objects
        )
        self.layout = layout
        for k, obj in enumerate(self.pool.values()):
            if not self.active or any(obj is a for a in self.active):  # on the table; all at first
                obj.set_pose(Pose.create(self._park_pose(k)))
        self._poses = None
        self.active = [
            self.pool[(s, c)] for s, c in zip(layout["shapes"], layout["colours"], strict=True)
        ]
        self.goal_boxes = []
        for k, shape in enumerate(layout["shapes"]):
            self.set_object(k, CELLS[layout["goal_cells"][k]])
            p, rot = self.object_pose(k)
            self.goal_boxes.append(metrics.box_from_pose(p, rot, SHAPES[shape]))

    def set_object(self, k: int, xy: np.ndarray) -> None:
        """Teleport object ``k`` to stand at ``xy`` on the table (used at reset only)."""
        shape = self.layout["shapes"][k]
        q = _UPRIGHT.get(shape, (1.0, 0.0, 0.0, 0.0))
        p = [float(xy[0]), float(xy[1]), rest_height(shape)]
        self.active[k].set_pose(Pose.create(sapien.Pose(p=p, q=list(q))))
        self.active[k].set_linear_velocity(torch.zeros(3))
        self.active[k].set_angular_velocity(torch.zeros(3))
        self._poses = None

    def object_pose(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """World position and 3x3 rotation matrix of object ``k`` (cached per control step)."""
        if self._poses is None:
            # One read per control step: the oracle and cell look-ups ask many times.
            raw = [obj.pose.raw_pose[0].cpu().numpy().astype(float) for obj in self.active]
            self._poses = [(r[:3], metrics.quaternion_matrix(r[3:])) for r in raw]
        return self._poses[k]

    def _after_control_step(self):
        self._poses = None

    def energies(self) -> list[float]:
        """Per-object energy against the goal layout (0 = in place)."""
        out = []
        for k, shape in enumerate(self.layout["shapes"]):
            p, rot = self.object_pose(k)
            box = metrics.box_from_pose(p, rot, SHAPES[shape])
            out.append(metrics.object_energy(box, self.goal_boxes[k]))
        return out

    def evaluate(self) -> dict:
        """``success``: all objects in place. Runs once per control step, so kept cheap."""
        if not self.active:
            return {"success": torch.zeros(1, dtype=torch.bool)}
        done = max(self.energies()) <= metrics.ENERGY_EPS
        return {"success": torch.tensor([done])}

    def render_rgb(self) -> np.ndarray:
        """The fixed camera's image, uint8 (H, W, 3); the only render of a decision."""
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        camera = self.scene.sensors["table_camera"]
        camera.capture()
        rgb = camera.get_obs(rgb=True, depth=False, position=False, segmentation=False)["rgb"]
        return rgb[0, ..., :3].cpu().numpy().astype(np.uint8)
