"""The simulated arm as a `Robot`: absolute tool poses each control cycle, through IK to
stiff joint servos (position mode), or through a Cartesian spring (stiffness mode)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import NDArray

from hrca.devices import Robot, RobotMode, RobotState
from hrca.errors import InvalidInputError, UnreachablePoseError
from hrca.geometry import Pose
from hrca.sim.arm import JOINT_NAMES, SERVO_KP, SERVO_KV
from hrca.sim.cell import SimCell
from hrca.validation import finite_array

#: Control period of a MELFA CR800 controller in real-time external control [s].
MELFA_PERIOD = 0.0035
#: Largest step between two consecutive commands: [m] and [rad] (≈ 2.9 m/s, 14 rad/s).
MAX_STEP = (0.010, 0.05)
#: Effective mass [kg] and inertia [kg·m²] that set the damping of the Cartesian spring
#: (critically damped).
SPRING_MASS, SPRING_INERTIA = 3.0, 0.03


def _body_rotation(new: NDArray, old: NDArray) -> NDArray:
    """Rotation vector (3,) [rad] from orientation `old` to `new`, in the `old` frame."""
    turn = np.empty(3)
    mujoco.mju_subQuat(turn, new, old)
    return turn


class SimRobot(Robot):
    """The twin's arm.

    Parameters
    ----------
    cell : SimCell
        The simulation it moves in.
    period : float
        Control period [s]; each command runs the physics until the next multiple of it.
    max_step : tuple of float, (2,)
        Largest change of commanded pose per cycle [m], [rad]; larger ones are refused.
    """

    def __init__(
        self, cell: SimCell, period: float = MELFA_PERIOD, max_step: tuple[float, float] = MAX_STEP
    ) -> None:
        self.cell = cell
        self._period = period
        self.max_step = max_step
        self.mode = RobotMode.POSITION
        self.stiffness = np.zeros(6)
        self._joint_target = cell.data.qpos[:6].copy()
        self._commanded = cell.tool_pose()
        self._next_cycle = cell.time
        self._connected = False
        n = len(JOINT_NAMES)
        self._joints, self._joint_velocities = cell.data.qpos[:n], cell.data.qvel[:n]  # views

    @property
    def period(self) -> float:
        """Control period [s]."""
        return self._period

    @property
    def joint_limits(self) -> NDArray:
        """Joint limits (6, 2) [rad]."""
        return self.cell.ik.limits.copy()

    def connect(self) -> None:
        """Start from where the arm is, holding it."""
        self._connected = True
        self.hold()

    def close(self) -> None:
        """Hold the arm where it is."""
        if self._connected:
            self.hold()
        self._connected = False

    def state(self) -> RobotState:
        """Time, measured tool pose, joint positions and velocities."""
        return RobotState(
            self.cell.time,
            self.cell.tool_pose(),
            self._joints.copy(),
            self._joint_velocities.copy(),
        )

    def command(self, T_base_tool: Pose) -> RobotState:
        """Track `T_base_tool` for one control period (see `Robot.command`).

        In stiffness mode the pose anchors the Cartesian spring and the arm is not solved for.

        Raises
        ------
        InvalidInputError
            If `T_base_tool` is not a Pose.
        UnreachablePoseError
            If the pose is farther than `max_step` from the previous command, or (position
            mode) no joint solution reaches it; the arm holds for the cycle.
        """
        if not isinstance(T_base_tool, Pose):
            raise InvalidInputError(f"command needs a Pose, got {type(T_base_tool).__name__}")
        offset = T_base_tool.position - self._commanded.position
        distance = math.sqrt(offset.dot(offset))  # as np.linalg.norm, without its overhead
        turn = _body_rotation(T_base_tool.quaternion, self._commanded.quaternion)
        angle = math.sqrt(turn.dot(turn))
        if distance > self.max_step[0] or angle > self.max_step[1]:
            self._wait_cycle()
            raise UnreachablePoseError(
                f"commanded pose is {1e3 * distance:.1f} mm and {np.degrees(angle):.2f}° from "
                f"the previous command; at most {1e3 * self.max_step[0]:.1f} mm and "
                f"{np.degrees(self.max_step[1]):.2f}° per cycle: holding"
            )
        if self.mode is RobotMode.POSITION:
            try:
                self._joint_target = self.cell.ik.solve(T_base_tool, self._joint_target)
            except UnreachablePoseError:
                self._wait_cycle()
                raise
            self.cell.data.ctrl[:6] = self._joint_target
        else:
            self._set_spring_target(T_base_tool, self._commanded)
        self._commanded = T_base_tool
        return self._wait_cycle()

    def _wait_cycle(self) -> RobotState:
        self._next_cycle = max(self._next_cycle, self.cell.time) + self._period
        self.cell.advance_to(self._next_cycle)
        return self.state()

    def _set_spring_target(self, pose: Pose, previous: Pose | None = None) -> None:
        """Move the spring's anchor to `pose`.

        With the `previous` anchor, its velocity (in its own frame) is fed forward to the
        damper.
        """
        data = self.cell.data
        data.mocap_pos[0] = pose.position
        data.mocap_quat[0] = pose.quaternion
        n = len(JOINT_NAMES)
        if previous is None:
            data.ctrl[n : 2 * n] = 0.0
            return
        velocity = np.empty(3)
        inverse = np.empty(4)
        mujoco.mju_negQuat(inverse, pose.quaternion)
        mujoco.mju_rotVecQuat(velocity, pose.position - previous.position, inverse)
        data.ctrl[n : n + 3] = velocity / self._period
        data.ctrl[n + 3 : 2 * n] = (
            _body_rotation(pose.quaternion, previous.quaternion) / self._period
        )

    def set_mode(self, mode: RobotMode, stiffness: NDArray | None = None) -> None:
        """Position mode, or stiffness mode with a diagonal stiffness.

        Parameters
        ----------
        mode : RobotMode
            POSITION or STIFFNESS.
        stiffness : numpy.ndarray, (6,), optional
            The stiffness of stiffness mode, tool frame [N/m ×3, N·m/rad ×3], ≥ 0.

        Raises
        ------
        InvalidInputError
            If `mode` is not a RobotMode, or stiffness mode lacks a valid `stiffness`.
        """
        model = self.cell.model
        n = len(JOINT_NAMES)
        if mode is RobotMode.STIFFNESS:
            if stiffness is None:
                raise InvalidInputError("stiffness mode needs the stiffness (6,)")
            k = finite_array("stiffness", stiffness, (6,))
            if np.any(k < 0):
                raise InvalidInputError(f"stiffness must be ≥ 0, got {k}")
            inertia = np.array([SPRING_MASS] * 3 + [SPRING_INERTIA] * 3)
            damping = 2.0 * np.sqrt(k * inertia)
            self._set_spring_target(self._commanded)
            model.actuator_biasprm[n : 2 * n, 1] = -k
            model.actuator_biasprm[n : 2 * n, 2] = -damping
            model.actuator_gainprm[n : 2 * n, 0] = damping
            self.cell.data.ctrl[n : 2 * n] = 0.0
            model.actuator_gainprm[:n, 0] = 0.0
            model.actuator_biasprm[:n, 1:3] = 0.0
            self.stiffness = k
        elif mode is RobotMode.POSITION:
            self.cell.data.ctrl[:n] = self.cell.data.qpos[:n]
            self._joint_target = self.cell.data.qpos[:n].copy()
            self._commanded = self.cell.tool_pose()
            model.actuator_biasprm[n : 2 * n, 1:3] = 0.0
            model.actuator_gainprm[n : 2 * n, 0] = 0.0
            model.actuator_gainprm[:n, 0] = SERVO_KP
            model.actuator_biasprm[:n, 1] = -np.array(SERVO_KP)
            model.actuator_biasprm[:n, 2] = -np.array(SERVO_KV)
            self.stiffness = np.zeros(6)
        else:
            raise InvalidInputError(f"mode must be a RobotMode, got {mode!r}")
        self.mode = mode

    def hold(self) -> RobotState:
        """Hold the measured pose."""
        n = len(JOINT_NAMES)
        self._joint_target = self.cell.data.qpos[:n].copy()
        self._commanded = self.cell.tool_pose()
        if self.mode is RobotMode.POSITION:
            self.cell.data.ctrl[:n] = self._joint_target
        else:
            self._set_spring_target(self._commanded)
        return self.state()
