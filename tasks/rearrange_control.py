"""A scripted Cartesian controller that carries out pick and place decisions under physics.

mplib's motion planner segfaults with numpy >= 2 (docs/reference.md §7), so motions are straight
lines of the tool centre point (TCP) with the gripper pointing down: every control step
moves the TCP target at most ``speed`` metres, solves inverse kinematics for it with
SAPIEN's Pinocchio model (warm-started from the previous solution) and sends the joint
angles to ManiSkill's ``pd_joint_pos`` controller (PD control under physics); then it
waits until the TCP has converged. (ManiSkill's own ``pd_ee_pose`` does the same IK but
with several times the per-step overhead, which dominated the cost of a decision.)
Grasping is physical: the fingers close on the object and friction holds it; nothing is
attached by a constraint.

A pick goes above the object at carry height, down to its centre, closes, lifts and
returns to the home pose (out of the camera's view of the workspace, so that decision
images show the table unoccluded, with the held object visible in the gripper). A place
goes above the target, lowers until the object is ``drop_gap`` above the table, opens,
lifts and returns home.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import sapien
from mani_skill.agents.controllers.utils.kinematics import Kinematics

if TYPE_CHECKING:  # the env module imports ManiSkill; this one is imported by it
    from tasks.rearrange_scene import FGBenchRearrangeEnv

DOWN = (0.0, 1.0, 0.0, 0.0)
"""TCP orientation (quaternion w, x, y, z in the robot base frame): pointing down, fingers
closing along y."""
GRIPPER_OPEN, GRIPPER_CLOSED = 1.0, -1.0
"""Normalised gripper actions (ManiSkill maps [-1, 1] to finger targets [-0.01, 0.04] m)."""


class CartesianController:
    """Moves the Panda's TCP along straight lines through ``env.step`` (physics included).

    Args:
        env: the ManiSkill task; must use ``control_mode="pd_joint_pos"``.
        speed: largest TCP target displacement per control step (metres).
        carry_height: TCP height for moves over the table (clears 4 cm objects held
            under the gripper).
        tolerance: distance (metres) at which a waypoint counts as reached.
        max_settle: extra control steps allowed per waypoint to converge.
        drop_gap: height above the table at which a placed object is released.
    """

    def __init__(
        self,
        env: FGBenchRearrangeEnv,
        speed: float = 0.04,
        carry_height: float = 0.12,
        tolerance: float = 0.004,
        max_settle: int = 12,
        drop_gap: float = 0.004,
    ):
        self.env = env
        self.speed, self.carry_height = speed, carry_height
        self.tolerance, self.max_settle, self.drop_gap = tolerance, max_settle, drop_gap
        self.gripper = GRIPPER_OPEN
        self.control_steps = 0
        arm = env.agent.controller.controllers["arm"]
        self.ik = Kinematics(
            env.agent.urdf_path, env.agent.ee_link_name, env.agent.robot, arm.active_joint_indices
        )
        self._solution: np.ndarray | None = None  # last IK result (Pinocchio joint order)
        self._last_joints: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the IK warm start and open the gripper (the env has been reset)."""
        self._solution = self._last_joints = None
        self.gripper = GRIPPER_OPEN

    def _joint_targets(self, target: np.ndarray) -> np.ndarray | None:
        """Arm joint angles that put the TCP at ``target`` (world xyz), or None."""
        ik = self.ik
        if self._solution is None:
            qpos = self.env.agent.robot.get_qpos()[0].cpu().numpy()
            self._solution = qpos[ik.pmodel_active_joint_indices.cpu().numpy()]
        base = self.env.agent.robot.pose.p[0].cpu().numpy()
        result, success, _ = ik.pmodel.compute_inverse_kinematics(
            ik.end_link_idx,
            sapien.Pose(p=(np.asarray(target) - base).tolist(), q=list(DOWN)),
            initial_qpos=self._solution,
            active_qmask=ik.qmask,
            max_iterations=100,
        )
        if not success:
            return None
        self._solution = result
        return result[ik.pmodel_controlled_joint_indices.cpu().numpy()]

    def tcp(self) -> np.ndarray:
        """TCP position in the world frame."""
        return self.env.agent.tcp_pose.p[0].cpu().numpy().astype(float)

    def _send(self, target: np.ndarray) -> None:
        joints = self._joint_targets(target)
        if joints is None:  # unreachable: hold the last joint targets
            arm = self.env.agent.controller.controllers["arm"]
            now = self.env.agent.robot.get_qpos()[0, arm.active_joint_indices].cpu().numpy()
            joints = self._last_joints if self._last_joints is not None else now
        self._last_joints = joints
        action = np.concatenate([joints, [self.gripper]]).astype(np.float32)
        # _step_action runs the controller and physics only: env.step would also compute
        # info, observations and reward on every control step, which a decision never reads.
        self.env._step_action(action)
        self.control_steps += 1

    def move_to(self, target: np.ndarray) -> None:
        """Go to ``target`` (world xyz) in a straight line, then wait until converged."""
        target = np.asarray(target, dtype=float)
        start = self.tcp()
        distance = float(np.linalg.norm(target - start))
        n = max(1, int(np.ceil(distance / self.speed)))
        for k in range(1, n + 1):
            self._send(start + (target - start) * k / n)
        for _ in range(self.max_settle):
            if np.linalg.norm(self.tcp() - target) < self.tolerance:
                break
            self._send(target)

    def actuate(self, value: float, steps: int = 8) -> None:
        """Open (``GRIPPER_OPEN``) or close the gripper, holding the TCP where it is."""
        self.gripper = value
        hold = self.tcp()
        for _ in range(steps):
            self._send(hold)

    def go_home(self) -> None:
        """Rise to carry height, then go to the home TCP position."""
        here = self.tcp()
        if here[2] < self.carry_height - self.tolerance:
            self.move_to([here[0], here[1], self.carry_height])
        self.move_to(self.env.home_tcp)

    def pick(self, position: np.ndarray) -> None:
        """Grasp the object centred at ``position`` (world xyz) and carry it home."""
        x, y, z = np.asarray(position, dtype=float)
        self.actuate(GRIPPER_OPEN, steps=2)
        self.move_to([x, y, self.carry_height])
        self.move_to([x, y, z])
        self.actuate(GRIPPER_CLOSED)
        self.move_to([x, y, self.carry_height])
        self.go_home()

    def place(self, object_position: np.ndarray, target_xy: np.ndarray, rest_z: float) -> None:
        """Put the held object (now at ``object_position``) down centred at ``target_xy``.

        Args:
            object_position: the held object's centre now (world xyz).
            target_xy: where its centre should land on the table.
            rest_z: height of its centre when resting on the table.
        """
        # The object need not sit exactly at the TCP; keep its offset so that it, not
        # the TCP, lands on the target.
        offset = np.asarray(object_position, dtype=float) - self.tcp()
        tx, ty = np.asarray(target_xy, dtype=float) - offset[:2]
        self.move_to([tx, ty, self.carry_height])
        self.move_to([tx, ty, rest_z + self.drop_gap - offset[2]])
        self.actuate(GRIPPER_OPEN, steps=6)
        self.move_to([tx, ty, self.carry_height])
        self.go_home()
