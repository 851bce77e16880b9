"""A Mitsubishi MELFA arm as a `Robot`, through real-time external control (Mxt).

The robot program opens a socket to the PC and runs ``Mxt 1,1,10`` (pose targets; ``Mxt 1,0``
for joint targets), see docs/real-cell.md. Then every control cycle the PC sends one command
packet (`hrca.hardware.mxt`) with an absolute target and an increasing counter, and the
controller answers with its feedback: measured pose, joints and posture flags.

Boundary conversions: positions mm ↔ m; orientation (A, B, C) [rad] with
R = Rz(C)·Ry(B)·Rx(A) in the robot base frame (roll, pitch, yaw about the fixed base axes)
↔ quaternion (w, x, y, z). Targets send A and C as the equivalent angles nearest the last
feedback, so a tool pointing down (A ≈ ±π) never jumps by 2π between cycles.

Reply bookkeeping, by the reply's counter (`c_count`, which the controller is taken to echo
from the command it answers): a reply to this cycle's command ends the cycle; none within
`reply_timeout` (two periods) counts the cycle as *lost*; a reply to an earlier command that
still comes is *late* (its feedback is used if it is the newest); one whose counter was seen
already is *duplicated*, one older than the newest seen is *reordered* (both ignored); one
that does not parse is *malformed* (ignored, its error kept). `max_lost` lost cycles in a row
stop the robot: DeviceError, and nothing more is sent but END.

I/O: `request_io` puts one I/O request (`IoRequest`: write general outputs, read inputs or
outputs) into the next command packet; `io` is the I/O part of the newest reply (`IoReading`),
so a hand's outputs are set and its check inputs read without a second channel
(`hrca.hardware.melfa_hand`).

Stiffness mode: the MELFA's compliance control (``Cmp Tool`` / ``CmpG``) is set by the robot
program before ``Mxt``, not from the PC, so it cannot be switched or tuned from here. A robot
built with `program_stiffness` (what the program sets up) accepts STIFFNESS with that
stiffness only; without it STIFFNESS is refused.
"""

from __future__ import annotations

import enum
import logging
import socket
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.devices import Clock, Robot, RobotMode, RobotState
from hrca.errors import DeviceError, InvalidInputError, UnreachablePoseError
from hrca.geometry import Pose, quat_angle, quat_multiply
from hrca.hardware.clock import WallClock
from hrca.hardware.mxt import (
    MXT_PORT,
    Command,
    DataType,
    IoType,
    MxtBlock,
    MxtPacket,
    MxtPose,
    decode,
    encode,
)
from hrca.validation import finite_array, positive_float

logger = logging.getLogger(__name__)

_COUNTER = 1 << 32
_TIMER = 1 << 16
_U16 = 1 << 16
_RECEIVE_BYTES = 1024
_HISTORY = 1 << 18


class ControllerType(enum.Enum):
    """MELFA controller families and their Mxt cycle."""

    CR800 = "CR800"
    Q = "Q"

    @property
    def period(self) -> float:
        """Mxt communication cycle [s]: 3.5 ms on CR800-D/R, 7.1 ms on Q."""
        return 0.0035 if self is ControllerType.CR800 else 0.0071


def abc_to_quaternion(abc: ArrayLike) -> NDArray:
    """Quaternion (4,) (w, x, y, z) of MELFA angles (A, B, C) (3,) [rad]:
    R = Rz(C)·Ry(B)·Rx(A)."""
    a, b, c = 0.5 * np.asarray(abc, dtype=np.float64)
    qx = np.array([np.cos(a), np.sin(a), 0.0, 0.0])
    qy = np.array([np.cos(b), 0.0, np.sin(b), 0.0])
    qz = np.array([np.cos(c), 0.0, 0.0, np.sin(c)])
    return quat_multiply(qz, quat_multiply(qy, qx))


def quaternion_to_abc(q: ArrayLike) -> NDArray:
    """MELFA angles (A, B, C) (3,) [rad] of a unit quaternion (4,) (w, x, y, z); B in
    [−π/2, π/2]; at B = ±π/2 (gimbal lock) A is 0."""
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


def _newer(a: int, b: int) -> bool:
    """Whether counter a comes after b (serial arithmetic on u32)."""
    return 0 < (a - b) % _COUNTER < _COUNTER // 2


@dataclass(frozen=True)
class MxtStatistics:
    """Link figures since `connect`.

    cycles: command packets sent; answered: cycles whose own reply came in time; lost,
    late, duplicated, reordered, malformed: replies as in the module docstring;
    missed_cycles: periods skipped between two sends (a send interval of n·period counts
    n − 1); controller_timeouts: increase of the controller's timeout counter (`t_count`);
    cycle_p50, cycle_p99, cycle_max: send interval statistics [s] (NaN before two sends).
    """

    cycles: int
    answered: int
    lost: int
    late: int
    duplicated: int
    reordered: int
    malformed: int
    missed_cycles: int
    controller_timeouts: int
    cycle_p50: float
    cycle_p99: float
    cycle_max: float


@dataclass(frozen=True)
class IoRequest:
    """The I/O fields of one command: write the `mask` bits of `data` to the 16 general
    outputs from signal `bit_top` (when `write` is OUT), and ask for the 16 signals of kind
    `read` (IN or OUT) from `bit_top`."""

    bit_top: int
    write: IoType = IoType.NULL
    mask: int = 0
    data: int = 0
    read: IoType = IoType.NULL

    def __post_init__(self) -> None:
        for name in ("bit_top", "mask", "data"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < _U16:
                raise InvalidInputError(f"{name} must be an integer in [0, 65535], got {value!r}")
        if self.write not in (IoType.NULL, IoType.OUT):
            raise InvalidInputError(f"only outputs can be written, got write={self.write!r}")


@dataclass(frozen=True)
class IoReading:
    """The I/O part of a reply: the kind of signals (`IoType`), the first signal number and
    the 16 signals' states (bit i = signal bit_top + i)."""

    kind: IoType
    bit_top: int
    data: int

    def bit(self, signal: int) -> bool | None:
        """State of `signal`, or None if the reading does not cover it."""
        offset = signal - self.bit_top
        covered = self.kind is not IoType.NULL and 0 <= offset < 16
        return bool(self.data >> offset & 1) if covered else None


class MelfaRobot(Robot):
    """A MELFA arm under Mxt.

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
        self.address = (host, int(port))
        self.controller = controller
        self._joint_limits = finite_array("joint_limits", joint_limits, (6, 2))
        if np.any(self._joint_limits[:, 0] >= self._joint_limits[:, 1]):
            raise InvalidInputError(f"joint_limits must be lower < upper, got {joint_limits}")
        self.max_step = (
            positive_float("max_step[0]", max_step[0]),
            positive_float("max_step[1]", max_step[1]),
        )
        self.max_joint_step = positive_float("max_joint_step", max_joint_step)
        if max_lost < 1:
            raise InvalidInputError(f"max_lost must be ≥ 1, got {max_lost}")
        self.max_lost = int(max_lost)
        self.reply_timeout = positive_float(
            "reply_timeout", 2.0 * controller.period if reply_timeout is None else reply_timeout
        )
        self.connect_timeout = positive_float("connect_timeout", connect_timeout)
        self.program_stiffness = (
            None
            if program_stiffness is None
            else finite_array("program_stiffness", program_stiffness, (6,))
        )
        self.clock = clock or WallClock()
        self.local_port = int(local_port)
        self.mode = RobotMode.POSITION
        self.stiffness = np.zeros(6)
        self._socket: socket.socket | None = None
        self._reset_link()

    def _reset_link(self) -> None:
        self._counter = 0
        self._newest = 0
        self._state: RobotState | None = None
        self._feedback: MxtPose | None = None
        self._joints8 = np.zeros(8)
        self._commanded: Pose | None = None
        self._commanded_joints: NDArray | None = None
        self._fault: str | None = None
        self.last_error: str | None = None
        self._lost_in_row = 0
        self._counts = dict.fromkeys(
            ("cycles", "answered", "lost", "late", "duplicated", "reordered", "malformed"), 0
        )
        self._missed = 0
        self._timer_start: int | None = None
        self._timeouts = 0
        self._io_request: IoRequest | None = None
        self._io: IoReading | None = None
        self._last_send: float | None = None
        self._intervals: deque[float] = deque(maxlen=_HISTORY)

    @property
    def period(self) -> float:
        """Control period [s] (the controller's Mxt cycle)."""
        return self.controller.period

    @property
    def joint_limits(self) -> NDArray:
        """Joint limits (6, 2) [rad]."""
        return self._joint_limits.copy()

    def connect(self) -> None:
        """Open the UDP link and send NULL commands until the controller answers.

        Raises
        ------
        DeviceError
            If the socket cannot be opened or no valid reply comes within `connect_timeout`.
        """
        if self._socket is not None:
            return
        self._reset_link()
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind(("", self.local_port))
            sock.connect(self.address)
        except OSError as error:
            raise DeviceError(f"cannot open the Mxt link to {self.address}: {error}") from error
        self._socket = sock
        deadline = time.monotonic() + self.connect_timeout
        while self._state is None and time.monotonic() < deadline:
            self._cycle(Command.NULL, DataType.NULL, None, count_lost=False)
        if self._state is None:
            self._socket = None
            sock.close()
            detail = f" (last error: {self.last_error})" if self.last_error else ""
            raise DeviceError(
                f"no reply from the MELFA controller at {self.address[0]}:{self.address[1]} "
                f"within {self.connect_timeout:g} s; is the robot program running Mxt?{detail}"
            )
        self._commanded = self._state.tool
        logger.info("Mxt link to %s:%d open", *self.address)

    def close(self) -> None:
        """Send END (the robot program leaves Mxt and the arm holds) and close the link."""
        if self._socket is None:
            return
        try:
            self._counter = (self._counter + 1) % _COUNTER
            self._socket.send(encode(MxtPacket(Command.END, c_count=self._counter)))
        except OSError as error:
            logger.warning("could not send END to the MELFA controller: %s", error)
        finally:
            self._socket.close()
            self._socket = None

    def state(self) -> RobotState:
        """The latest feedback: time [s], tool pose, joints (6,) [rad], joint velocities (6,)
        [rad/s] (differences of consecutive feedback)."""
        if self._state is None:
            raise DeviceError("the MELFA robot is not connected; call connect() first")
        return self._state

    def request_io(self, request: IoRequest) -> None:
        """Send `request` with the next command packet (one packet; a later request made
        before it is sent replaces it)."""
        if not isinstance(request, IoRequest):
            raise InvalidInputError(f"request_io needs an IoRequest, got {request!r}")
        self._io_request = request

    @property
    def io(self) -> IoReading | None:
        """The I/O part of the newest reply (kind NULL when its command asked for none), or
        None before the first reply."""
        return self._io

    def statistics(self) -> MxtStatistics:
        """Link figures since `connect`."""
        intervals = np.array(self._intervals)
        if intervals.size:
            p50, p99 = np.percentile(intervals, (50, 99))
            longest = intervals.max()
        else:
            p50 = p99 = longest = float("nan")
        return MxtStatistics(
            **self._counts,
            missed_cycles=self._missed,
            controller_timeouts=self._timeouts,
            cycle_p50=float(p50),
            cycle_p99=float(p99),
            cycle_max=float(longest),
        )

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
        if self._fault is None and self._socket is not None:
            self._send_pose(state.tool)
        return self.state()

    def _require_link(self) -> RobotState:
        state = self.state()
        if self._socket is None:
            raise DeviceError("the MELFA robot is not connected; call connect() first")
        if self._fault is not None:
            raise DeviceError(f"the MELFA robot has stopped: {self._fault}")
        return state

    def _send_pose(self, pose: Pose) -> None:
        feedback = self._feedback or MxtPose()
        a, b, c = quaternion_to_abc(pose.quaternion)
        # A and C as the equivalent angles nearest the feedback: no 2π jump at ±π.
        a = feedback.a + _wrap(a - feedback.a)
        c = feedback.c + _wrap(c - feedback.c)
        x, y, z = 1e3 * pose.position
        target = MxtPose(x, y, z, a, b, c, feedback.l1, feedback.l2, feedback.sflg1, feedback.sflg2)
        self._cycle(Command.MOVE, DataType.POSE, target)

    def _send_joints(self, joints: NDArray) -> None:
        values = self._joints8.copy()
        values[:6] = joints
        self._cycle(Command.MOVE, DataType.JOINT, tuple(float(v) for v in values))

    def _cycle(
        self,
        command: Command,
        send_type: DataType,
        data: MxtPose | tuple[float, ...] | None,
        count_lost: bool = True,
    ) -> None:
        """Send one command and wait for its reply (or `reply_timeout`)."""
        assert self._socket is not None
        self._counter = (self._counter + 1) % _COUNTER
        io = self._io_request or IoRequest(0)
        self._io_request = None
        packet = MxtPacket(
            command,
            send_type,
            DataType.FB_POSE,
            data,
            send_io_type=io.write,
            recv_io_type=io.read,
            bit_top=io.bit_top,
            bit_mask=io.mask,
            io_data=io.data,
            c_count=self._counter,
            blocks=(MxtBlock(DataType.FB_JOINT), MxtBlock(), MxtBlock()),
        )
        sent = time.monotonic()
        if self._last_send is not None:
            interval = sent - self._last_send
            self._intervals.append(interval)
            skipped = round(interval / self.period) - 1
            if interval > 1.5 * self.period and skipped > 0:
                self._missed += skipped
        self._last_send = sent
        try:
            self._socket.send(encode(packet))
        except OSError as error:
            self.last_error = f"send failed: {error}"
        self._counts["cycles"] += 1
        if self._await(self._counter, sent + self.reply_timeout):
            self._counts["answered"] += 1
            self._lost_in_row = 0
            return
        if not count_lost:
            return
        self._counts["lost"] += 1
        self._lost_in_row += 1
        logger.warning("Mxt cycle %d: no reply in %.1f ms", self._counter, 1e3 * self.reply_timeout)
        if self._lost_in_row >= self.max_lost:
            detail = f" (last error: {self.last_error})" if self.last_error else ""
            self._fault = f"{self._lost_in_row} replies in a row lost{detail}"
            self._commanded = self.state().tool
            raise DeviceError(f"the MELFA robot has stopped: {self._fault}")

    def _await(self, counter: int, deadline: float) -> bool:
        """Read replies until the one to `counter` (True) or the deadline (False)."""
        assert self._socket is not None
        while (remaining := deadline - time.monotonic()) > 0.0:
            self._socket.settimeout(remaining)
            try:
                raw = self._socket.recv(_RECEIVE_BYTES)
            except TimeoutError:
                return False
            except OSError as error:  # e.g. ICMP port unreachable on a connected socket
                self.last_error = f"receive failed: {error}"
                time.sleep(min(remaining, self.period))
                continue
            try:
                reply = decode(raw, reply=True)
                pose, joints = self._feedback_of(reply)
            except DeviceError as error:
                self._counts["malformed"] += 1
                self.last_error = str(error)
                logger.warning("Mxt reply rejected: %s", error)
                continue
            number = reply.c_count
            if self._state is not None and not _newer(number, self._newest):
                kind = "duplicated" if number == self._newest else "reordered"
                self._counts[kind] += 1
                continue
            if _newer(number, counter):
                self._counts["malformed"] += 1
                self.last_error = f"reply to command {number}, which was never sent"
                continue
            self._accept(reply, pose, joints)
            if number == counter:
                return True
            self._counts["late"] += 1
        return False

    @staticmethod
    def _feedback_of(reply: MxtPacket) -> tuple[MxtPose, NDArray]:
        if not isinstance(reply.data, MxtPose):
            raise DeviceError(
                f"malformed Mxt reply: data holds {reply.recv_type.name}, expected FB_POSE"
            )
        block = reply.blocks[0]
        if block.recv_type is not DataType.FB_JOINT or not isinstance(block.data, tuple):
            raise DeviceError(
                f"malformed Mxt reply: block 1 holds {block.recv_type.name}, expected FB_JOINT"
            )
        return reply.data, np.array(block.data, dtype=np.float64)

    def _accept(self, reply: MxtPacket, pose: MxtPose, joints8: NDArray) -> None:
        now = self.clock.now()
        T_base_tool = Pose.trusted(
            np.array([pose.x, pose.y, pose.z]) * 1e-3,
            abc_to_quaternion((pose.a, pose.b, pose.c)),
        )
        joints = joints8[:6]
        if self._state is None:
            velocities = np.zeros(6)
        else:
            cycles = (reply.c_count - self._newest) % _COUNTER
            velocities = (joints - self._state.joints) / (cycles * self.period)
        if self._timer_start is None:
            self._timer_start = reply.t_count
        else:
            self._timeouts += (reply.t_count - self._timer_start) % _TIMER
            self._timer_start = reply.t_count
        self._newest = reply.c_count
        kind = reply.send_io_type if reply.send_io_type in tuple(IoType) else IoType.NULL
        self._io = IoReading(IoType(kind), reply.bit_top, reply.io_data)
        self._feedback = pose
        self._joints8 = joints8
        self._state = RobotState(now, T_base_tool, joints, velocities)
