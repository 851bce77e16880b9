"""The MuJoCo twin of the cell: physics, its clock, and the devices on it.

`SimCell` owns the model and the simulation state and advances them; the devices
(`SimRobot`, `SimForceTorqueSensor`, `SimRGBDCamera`, `SimStepSignal`) implement the
interfaces of `hrca.devices` on top of it. Control code that commands the robot
drives simulated time: every `Robot.command` runs the physics for one control period.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np
from numpy.typing import NDArray

from hrca.devices import Clock
from hrca.geometry import Pose, quat_rotate
from hrca.sim.arm import JOINT_NAMES, READY, ToolGeometry
from hrca.sim.hand_body import HandGeometry
from hrca.sim.ik import InverseKinematics
from hrca.sim.model import BoardPlate, cell_model
from hrca.sim.scene import Scene, sample_scene
from hrca.validation import finite_array

#: A tool pose in front of the robot, pointing down, from which READY is refined.
HOME = Pose([0.45, 0.0, 0.30], [0.0, 1.0, 0.0, 0.0])


class SimCell:
    """Physics of the cell for one `Scene`.

    Parameters
    ----------
    scene : Scene
        Bar placement and appearance (see `sample_scene`).
    tool : ToolGeometry, optional
        The tool on the flange.
    board : BoardPlate, optional
        A plate in the cell (a calibration board, or a whiteboard to write on).
    hand : HandGeometry, optional
        A worker's forearm and hand that the camera sees (`hrca.sim.hand_body.SimHand`
        moves it); without one the model has none.
    """

    def __init__(
        self,
        scene: Scene,
        tool: ToolGeometry | None = None,
        board: BoardPlate | None = None,
        hand: HandGeometry | None = None,
    ) -> None:
        self.scene = scene
        self.tool = tool or ToolGeometry()
        self.board = board
        self.hand = hand
        self.model = cell_model(scene, self.tool, board, hand)
        self.data = mujoco.MjData(self.model)
        self.ik = InverseKinematics(
            self.model, "tcp", JOINT_NAMES, self.model.jnt_range[: len(JOINT_NAMES)].copy()
        )
        self.tcp_site = self.model.site("tcp").id
        self.gripper_body = self.model.body("gripper").id
        self.bolt_body = self.model.body("bolt").id
        self.bolt_tip_site = self.model.site("bolt_tip").id
        self.grip_weld = self.model.equality("grip").id
        bolt_joint = self.model.joint("bolt").id
        self._bolt_qpos = int(self.model.jnt_qposadr[bolt_joint])
        self._bolt_dof = int(self.model.jnt_dofadr[bolt_joint])
        self._bolt_weight = -self.model.body_mass[self.bolt_body] * self.model.opt.gravity
        self._no_torque = np.zeros(3)
        # Views into the state, looked up once (the step loop reads them every physics step).
        self._bolt_com = self.data.xipos[self.bolt_body]
        self._qfrc_applied = self.data.qfrc_applied
        self._eq_active = self.data.eq_active
        self._site_xpos, self._site_xmat = self.data.site_xpos, self.data.site_xmat
        self._xipos, self._xfrc_applied = self.data.xipos, self.data.xfrc_applied
        self._grip_relpose = self.model.eq_data[self.grip_weld].copy()
        self._listeners: list[Callable[[], None]] = []
        self._push = np.zeros(6)
        self._pushing = False
        self.reset()

    @classmethod
    def from_seed(cls, seed: int, **scene_options) -> SimCell:
        """A cell with the scene `sample_scene(seed, ...)`."""
        return cls(sample_scene(seed, **scene_options))

    @property
    def timestep(self) -> float:
        """Physics step [s]."""
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    def reset(self, joints: NDArray | None = None) -> None:
        """Back to t = 0, the arm at rest and the bolt held in the gripper.

        Parameters
        ----------
        joints : numpy.ndarray, (6,), optional
            The arm's joint angles [rad] (default: home, tool down).
        """
        self.model.eq_data[self.grip_weld] = self._grip_relpose
        mujoco.mj_resetData(self.model, self.data)
        if joints is None:
            joints = self.ik.solve(HOME, READY)
        self.data.qpos[: len(JOINT_NAMES)] = joints
        self.data.ctrl[: len(JOINT_NAMES)] = joints
        mujoco.mj_kinematics(self.model, self.data)
        held = self.tool_pose()
        self.data.qpos[self._bolt_qpos : self._bolt_qpos + 7] = np.concatenate(
            (held.position, held.quaternion)
        )
        mujoco.mj_forward(self.model, self.data)
        self.push(np.zeros(3))

    @property
    def bolt_held(self) -> bool:
        """Whether the gripper's weld holds the bolt."""
        return bool(self.data.eq_active[self.grip_weld])

    def on_step(self, listener: Callable[[], None]) -> None:
        """Call `listener()` after every physics step (sensors sample there)."""
        self._listeners.append(listener)

    def step(self, n: int = 1) -> None:
        """Advance the physics by `n` steps.

        Positions (poses of bodies and sites) are then those of the new state (mj_step leaves
        them one step behind).
        """
        model, data, listeners = self.model, self.data, self._listeners
        for _ in range(n):
            if self._pushing:
                self._apply_push()
            self._carry_bolt()
            mujoco.mj_step(model, data)
            for listener in listeners:
                listener()
        mujoco.mj_kinematics(model, data)

    def advance(self, duration: float) -> None:
        """Advance the physics by `duration` [s] (rounded to whole steps)."""
        self.step(max(0, round(duration / self.timestep)))

    def advance_to(self, time: float) -> None:
        """Advance the physics until the simulated time reaches `time` [s]."""
        self.step(max(0, math.ceil((time - self.time) / self.timestep - 1e-6)))

    def tool_pose(self) -> Pose:
        """T_base_tool: the TCP of the gripper, z along the bolt out of the tool.

        It is where the centre of the held bolt's tip is (to the weld's ~1e-6 m); after a
        release it stays the gripper's point, so the robot is commanded the same way with or
        without the bolt.
        """
        return self._site_pose(self.tcp_site)

    def bolt_pose(self) -> Pose:
        """Ground truth T_base_bolt: the centre of the bolt's tip face, z away from its head.

        Equal to `tool_pose()` while held (for tests and evaluation only).
        """
        return self._site_pose(self.bolt_tip_site)

    def tool_velocity(self) -> tuple[NDArray, NDArray]:
        """Linear (3,) [m/s] and angular (3,) [rad/s] velocity of the TCP, base frame."""
        twist = np.empty(6)  # MuJoCo's order: angular, then linear
        mujoco.mj_objectVelocity(
            self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self.tcp_site, twist, 0
        )
        return twist[3:], twist[:3]

    def _site_pose(self, site: int) -> Pose:
        quaternion = np.empty(4)
        mujoco.mju_mat2Quat(quaternion, self._site_xmat[site])
        return Pose.trusted(self._site_xpos[site], quaternion)

    def push(self, force: NDArray, torque: NDArray | None = None) -> None:
        """Apply a force and a torque at the TCP until changed (a person's hand on the tool).

        Parameters
        ----------
        force : numpy.ndarray, (3,)
            Force at the TCP, base frame [N]; ``push(zeros)`` lets go.
        torque : numpy.ndarray, (3,), optional
            Torque, base frame [N·m] (default: none).
        """
        self._push[:3] = _vector("force", force)
        self._push[3:] = 0.0 if torque is None else _vector("torque", torque)
        self._pushing = any(self._push.tolist())
        if not self._pushing:
            self.data.xfrc_applied[self.gripper_body] = 0.0

    def _apply_push(self) -> None:
        force, torque = self._push[:3], self._push[3:]
        arm = self._site_xpos[self.tcp_site] - self._xipos[self.gripper_body]
        a0, a1, a2 = arm.tolist()
        f0, f1, f2 = force.tolist()
        t0, t1, t2 = torque.tolist()
        applied = self._xfrc_applied[self.gripper_body]
        applied[:3] = force
        # torque + cross(arm, force), in scalars (the same operations; every physics step)
        applied[3:] = (t0 + (a1 * f2 - a2 * f1), t1 + (a2 * f0 - a0 * f2), t2 + (a0 * f1 - a1 * f0))

    def _carry_bolt(self) -> None:
        """While held, the arm's gravity compensation carries the bolt too.

        As it carried the bolt when it was part of the gripper: the bolt's weight, lifted at
        its centre of mass through the gripper's joints (arm joint torques in qfrc_applied).
        The weight itself still reaches the F/T sensor through the weld.
        """
        load = self._qfrc_applied
        load[:] = 0.0
        if self._eq_active[self.grip_weld]:
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_applyFT(
                self.model,
                self.data,
                self._bolt_weight,
                self._no_torque,
                self._bolt_com,
                self.gripper_body,
                load,
            )

    def hole_tool_pose(self, hole: int, height: float = 0.0) -> Pose:
        """Ground truth T_base_tool with the bolt tip `height` [m] above the opening of `hole`.

        The bolt along the hole's axis (for tests and evaluation only).
        """
        T_base_hole = self.scene.hole_poses()[hole]
        flip = Pose([0.0, 0.0, height], [0.0, 1.0, 0.0, 0.0])  # tool z = −hole z
        return T_base_hole @ flip

    def T_base_sensor(self) -> Pose:
        """Pose of the F/T sensor's measuring face (the `ft` site) in the base frame."""
        site = self.model.site("ft").id
        quaternion = np.empty(4)
        mujoco.mju_mat2Quat(quaternion, self.data.site_xmat[site])
        return Pose(self.data.site_xpos[site].copy(), quaternion)

    def sensor_to_base(self, vector: NDArray) -> NDArray:
        """A vector (3,) in the sensor frame, in the base frame."""
        return quat_rotate(self.T_base_sensor().quaternion, vector)


def _vector(name: str, value: NDArray) -> NDArray:
    """`finite_array(name, value, (3,))`, sooner for a finite float (3,) array (a push is
    set every physics step while a worker pushes)."""
    if (
        type(value) is np.ndarray
        and value.shape == (3,)
        and value.dtype == np.float64
        and all(map(math.isfinite, value.tolist()))
    ):
        return value
    return finite_array(name, value, (3,))


class SimClock(Clock):
    """Simulated time: `sleep` advances the physics.

    Parameters
    ----------
    cell : SimCell
        The cell whose physics keeps the time.
    """

    def __init__(self, cell: SimCell) -> None:
        self.cell = cell

    def now(self) -> float:
        """Simulated time [s]."""
        return self.cell.time

    def sleep(self, duration: float) -> None:
        """Run the physics for `duration` [s]."""
        self.cell.advance(duration)
