"""A Mitsubishi MELFA arm as a `Robot`, through real-time external control (Mxt).

The robot program opens a socket to the PC and runs ``Mxt 1,1,10`` (pose targets; ``Mxt 1,0``
for joint targets), see docs/real-cell.md. Then every control cycle the PC sends one command
packet with an absolute target over the robot's `MxtLink` (`hrca.hardware.mxt_link`: the
socket, the counters, the reply bookkeeping, the I/O fields), and the controller answers with
its feedback: measured pose, joints and posture flags.

Boundary conversions: positions mm ↔ m; orientation (A, B, C) [rad] with
R = Rz(C)·Ry(B)·Rx(A) in the robot base frame (roll, pitch, yaw about the fixed base axes)
↔ quaternion (w, x, y, z). Targets carry A and C as the equivalent angles nearest the last
feedback (a tool pointing down, A ≈ ±π, never jumps by 2π between cycles) and the
feedback's posture flags unchanged.

Stiffness mode: the MELFA's compliance control (``Cmp Tool`` / ``CmpG``) is set by the robot
program before ``Mxt``, not from the PC, so it cannot be switched or tuned from here. A robot
built with `program_stiffness` (what the program sets up) accepts STIFFNESS with that
stiffness only; without it STIFFNESS is refused.
"""

from __future__ import annotations

import enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.devices import Clock, Robot, RobotMode, RobotState
from hrca.errors import DeviceError, InvalidInputError, UnreachablePoseError
from hrca.geometry import Pose, quat_angle, quat_multiply
from hrca.hardware.clock import WallClock
from hrca.hardware.mxt import MXT_PORT, Command, DataType, MxtPose
from hrca.hardware.mxt_link import IoReading, IoRequest, MxtFeedback, MxtLink, MxtStatistics
from hrca.validation import finite_array, positive_float


class ControllerType(enum.Enum):
    """MELFA controller families and their Mxt cycle."""

    CR800 = "CR800"
    Q = "Q"

    @property
    def period(self) -> float:
        """Mxt communication cycle [s]: 3.5 ms on CR800-D/R, 7.1 ms on Q."""
        return 0.0035 if self is ControllerType.CR800 else 0.0071


def abc_to_quaternion(abc: ArrayLike) -> NDArray:
    """The quaternion of MELFA angles.

    Parameters
    ----------
    abc : array-like, shape (3,)
        A, B, C [rad]: R = Rz(C)·Ry(B)·Rx(A) about the fixed base axes.

    Returns
    -------
    ndarray, shape (4,)
        The unit quaternion (w, x, y, z).
    """
    a, b, c = 0.5 * np.asarray(abc, dtype=np.float64)
    qx = np.array([np.cos(a), np.sin(a), 0.0, 0.0])
    qy = np.array([np.cos(b), 0.0, np.sin(b), 0.0])
    qz = np.array([np.cos(c), 0.0, 0.0, np.sin(c)])
    return quat_multiply(qz, quat_multiply(qy, qx))


def quaternion_to_abc(q: ArrayLike) -> NDArray:
    """The MELFA angles of a quaternion.

    Parameters
    ----------
    q : array-like, shape (4,)
        A unit quaternion (w, x, y, z).

    Returns
    -------
    ndarray, shape (3,)
        A, B, C [rad] with R = Rz(C)·Ry(B)·Rx(A); B in [−π/2, π/2]; at B = ±π/2 (gimbal
        lock) A is 0.
    """
    w, x, y, z = np.asarray(q, dtype=np.float64)
    r20 = 2.0 * (x * z - w * y)
    b = float(np.arcsin(np.clip(-r20, -1.0, 1.0)))
    if 1.0 - abs(r20) < 1e-12:
        c = np.arctan2(-2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z))
        return np.array([0.0, b, c])
    a = np.arctan2(2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))
    c = np.arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))
    return np.array([a, b, c])


def _wrap(angle: float) -> float:
    """The angle in [−π, π) [rad]."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


class MelfaRobot(Robot):
    """A MELFA arm under Mxt, on its own `MxtLink`.

    Parameters
    ----------
    host : str
        Controller address.
    joint_limits : array-like, shape (6, 2)
        Joint limits [rad], lower and upper (from the robot's specification).
    port : int
        Controller UDP port (10000).
    controller : ControllerType
        Sets the period.
    max_step : (float, float)
        Largest change of commanded pose per cycle [m], [rad]; larger ones are refused.
    max_joint_step : float
        Largest change of a commanded joint per cycle [rad].
    max_lost : int
        Lost cycles in a row that stop the robot.
    reply_timeout : float, optional
        How long to wait for a reply [s] (default two periods).
    connect_timeout : float
        How long `connect` waits for the controller's first reply [s].
    program_stiffness : array-like, shape (6,), optional
        Stiffness [N/m ×3, N·m/rad ×3] of the compliance the robot program sets up, if any.
    clock : Clock, optional
        Time stamps of the states (wall clock by default; share it with the F/T sensor).
    local_port : int
        UDP port to send from (0: any).

    Attributes
    ----------
    link : MxtLink
        The link the commands go over (address, timeouts, counters).
    """

    def __init__(
        self,
        host: str,
        joint_limits: ArrayLike,
        port: int = MXT_PORT,
        controller: ControllerType = ControllerType.CR800,
        max_step: tuple[float, float] = (0.001, 0.01),
        max_joint_step: float = 0.01,
        max_lost: int = 5,
        reply_timeout: float | None = None,
        connect_timeout: float = 1.0,
        program_stiffness: ArrayLike | None = None,
        clock: Clock | None = None,
        local_port: int = 0,
    ) -> None:
        self.controller = controller
        self._joint_limits = finite_array("joint_limits", joint_limits, (6, 2))
        if np.any(self._joint_limits[:, 0] >= self._joint_limits[:, 1]):
            raise InvalidInputError(f"joint_limits must be lower < upper, got {joint_limits}")
        self.max_step = (
            positive_float("max_step[0]", max_step[0]),
            positive_float("max_step[1]", max_step[1]),
        )
        self.max_joint_step = positive_float("max_joint_step", max_joint_step)
        self.clock = clock or WallClock()
        self.link = MxtLink(
            host,
            controller.period,
            port=port,
            max_lost=max_lost,
            reply_timeout=reply_timeout,
            connect_timeout=connect_timeout,
            clock=self.clock,
            local_port=local_port,
        )
        self.program_stiffness = (
            None
            if program_stiffness is None
            else finite_array("program_stiffness", program_stiffness, (6,))
        )
        self.mode = RobotMode.POSITION
        self.stiffness = np.zeros(6)
        self._commanded: Pose | None = None
        self._commanded_joints: NDArray | None = None
        self._measurement: tuple[MxtFeedback, RobotState] | None = None

    @property
    def period(self) -> float:
        """Control period [s] (the controller's Mxt cycle)."""
        return self.controller.period

    @property
    def joint_limits(self) -> NDArray:
        """Joint limits (6, 2) [rad]."""
        return self._joint_limits.copy()

    @property
    def last_error(self) -> str | None:
        """The link's last send, receive or reply error since `connect`, or None."""
        return self.link.last_error

    def connect(self) -> None:
        """Open the link (NULL commands until the controller answers); the first command is
        taken to be the measured pose.

        Raises
        ------
        DeviceError
            If the socket cannot be opened or no valid reply comes within `connect_timeout`.
        """
        if self.link.connected:
            return
        self._commanded = None
        self._commanded_joints = None
        self.link.connect()
        self._commanded = self.state().tool

    def close(self) -> None:
        """Send END (the robot program leaves Mxt and the arm holds) and close the link."""
        self.link.close()

    def state(self) -> RobotState:
        """The latest feedback: time [s], tool pose, joints (6,) [rad], joint velocities (6,)
        [rad/s] (differences of consecutive feedback).

        Raises
        ------
        DeviceError
            Before the first reply (not connected).
        """
        feedback = self.link.feedback
        if feedback is None:
            raise DeviceError("the MELFA robot is not connected; call connect() first")
        if self._measurement is None or self._measurement[0] is not feedback:
            self._measurement = (feedback, self._measured(feedback))
        return self._measurement[1]

    def request_io(self, request: IoRequest) -> None:
        """Send `request` with the next command packet (one packet; a later request made
        before it is sent replaces it), see `MxtLink.request_io`."""
        self.link.request_io(request)

    @property
    def io(self) -> IoReading | None:
        """The I/O part of the newest reply (kind NULL when its command asked for none), or
        None before the first reply."""
        feedback = self.link.feedback
        return None if feedback is None else feedback.io

    def statistics(self) -> MxtStatistics:
        """Link figures since `connect` (`MxtLink.statistics`)."""
        return self.link.statistics()

    def command(self, T_base_tool: Pose) -> RobotState:
        """Send the tool pose as this cycle's target and wait for the reply (see
        `Robot.command`).

        Raises
        ------
        UnreachablePoseError
            If the pose is farther than `max_step` from the previous command: the previous
            command is sent again instead.
        DeviceError
            If the link has failed (`max_lost` lost cycles in a row).
        """
        if not isinstance(T_base_tool, Pose):
            raise InvalidInputError(f"command needs a Pose, got {type(T_base_tool).__name__}")
        previous = self._require_link()
        reference = self._commanded or previous.tool
        distance = float(np.linalg.norm(T_base_tool.position - reference.position))
        angle = float(quat_angle(T_base_tool.quaternion, reference.quaternion))
        if distance > self.max_step[0] or angle > self.max_step[1]:
            self._send_pose(reference)
            raise UnreachablePoseError(
                f"commanded pose is {1e3 * distance:.2f} mm and {np.degrees(angle):.3f}° from "
                f"the previous command; at most {1e3 * self.max_step[0]:.2f} mm and "
                f"{np.degrees(self.max_step[1]):.3f}° per cycle: holding"
            )
        self._send_pose(T_base_tool)
        self._commanded = T_base_tool
        self._commanded_joints = None
        return self.state()

    def command_joints(self, joints: ArrayLike) -> RobotState:
        """Send joint targets (6,) [rad] for this cycle (the robot program must run
        ``Mxt 1,0``) and wait for the reply.

        Raises
        ------
        UnreachablePoseError
            If a joint is past its limit or farther than `max_joint_step` from the previous
            joint command (the measured joints after a pose command): the previous joint
            targets are sent again instead.
        """
        target = finite_array("joints", joints, (6,))
        previous = self._require_link()
        reference = (
            self._commanded_joints if self._commanded_joints is not None else previous.joints
        )
        outside = (target < self._joint_limits[:, 0]) | (target > self._joint_limits[:, 1])
        step = float(np.max(np.abs(target - reference)))
        if np.any(outside) or step > self.max_joint_step:
            self._send_joints(reference)
            self._commanded_joints = reference
            reason = (
                f"joint {int(np.argmax(outside)) + 1} is past its limit"
                if np.any(outside)
                else f"a joint moves {np.degrees(step):.3f}° in one cycle, at most "
                f"{np.degrees(self.max_joint_step):.3f}°"
            )
            raise UnreachablePoseError(f"joint command refused: {reason}; holding")
        self._send_joints(target)
        self._commanded_joints = target
        self._commanded = None
        return self.state()

    def set_mode(self, mode: RobotMode, stiffness: NDArray | None = None) -> None:
        """Position mode; or stiffness mode, only with the stiffness the robot program sets up
        (`program_stiffness`, to 1 %).

        Raises
        ------
        DeviceError
            For stiffness mode when the program sets up no compliance, or another stiffness.
        """
        if mode is RobotMode.POSITION:
            self.mode, self.stiffness = mode, np.zeros(6)
            return
        if mode is not RobotMode.STIFFNESS:
            raise InvalidInputError(f"mode must be a RobotMode, got {mode!r}")
        if stiffness is None:
            raise InvalidInputError("stiffness mode needs the stiffness (6,)")
        k = finite_array("stiffness", stiffness, (6,))
        if self.program_stiffness is None:
            raise DeviceError(
                "the MELFA's compliance is set by the robot program (Cmp Tool, CmpG) before "
                "Mxt, not from the PC; this cell declares none (robot.program_stiffness)"
            )
        if not np.allclose(k, self.program_stiffness, rtol=0.01, atol=0.0):
            raise DeviceError(
                f"stiffness {k} asked for, but the robot program sets up "
                f"{self.program_stiffness}; change CmpG in the program and the cell file"
            )
        self.mode, self.stiffness = mode, k

    def hold(self) -> RobotState:
        """Command the measured pose for one cycle. After a link failure nothing is sent
        (the controller's own Mxt timeout stops the arm) and the last state is returned."""
        state = self.state()
        self._commanded = state.tool
        self._commanded_joints = None
        if self.link.fault is None and self.link.connected:
            self._send_pose(state.tool)
        return self.state()

    def _require_link(self) -> RobotState:
        state = self.state()
        if not self.link.connected:
            raise DeviceError("the MELFA robot is not connected; call connect() first")
        if self.link.fault is not None:
            raise DeviceError(f"the MELFA robot has stopped: {self.link.fault}")
        return state

    def _send_pose(self, pose: Pose) -> None:
        """One cycle with `pose` as the target, in mm and A, B, C nearest the feedback."""
        feedback = self._newest().pose
        a, b, c = quaternion_to_abc(pose.quaternion)
        # A and C as the equivalent angles nearest the feedback: no 2π jump at ±π.
        a = feedback.a + _wrap(a - feedback.a)
        c = feedback.c + _wrap(c - feedback.c)
        x, y, z = 1e3 * pose.position
        target = MxtPose(x, y, z, a, b, c, feedback.l1, feedback.l2, feedback.sflg1, feedback.sflg2)
        self.link.cycle(Command.MOVE, DataType.POSE, target)

    def _send_joints(self, joints: NDArray) -> None:
        """One cycle with `joints` (6,) [rad] as the target; J7, J8 as measured."""
        values = self._newest().joints.copy()
        values[:6] = joints
        self.link.cycle(Command.MOVE, DataType.JOINT, tuple(float(v) for v in values))

    def _newest(self) -> MxtFeedback:
        """The link's newest feedback (the callers' `state()` has made sure there is one)."""
        feedback = self.link.feedback
        assert feedback is not None
        return feedback

    def _measured(self, feedback: MxtFeedback) -> RobotState:
        """The state of a reply: m and a quaternion; velocities from the reply before it."""
        pose = feedback.pose
        T_base_tool = Pose.trusted(
            np.array([pose.x, pose.y, pose.z]) * 1e-3,
            abc_to_quaternion((pose.a, pose.b, pose.c)),
        )
        joints = feedback.joints[:6]
        if feedback.previous_joints is None:
            velocities = np.zeros(6)
        else:
            velocities = (joints - feedback.previous_joints[:6]) / (feedback.gap * self.period)
        return RobotState(feedback.time, T_base_tool, joints, velocities)
