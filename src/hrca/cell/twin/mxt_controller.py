"""The twin's arm behind a MELFA controller's real-time external control (Mxt), on loopback:
what `hrca.hardware.melfa.MelfaRobot` talks to when the cell file points it at
`hrca twin-server`.

Each command packet (`hrca.hardware.mxt`) runs the twin's physics for one control period
(3.5 ms on a CR800): MOVE with a POSE target commands the `SimRobot` (mm → m, A/B/C →
quaternion, the driver's convention); NULL, and a target the twin refuses (a step too large,
no joint solution), hold the arm; JOINT targets are not served (the arm holds, a warning is
logged). The reply goes out when that period's wall time has come (one period after the
previous reply, or at once when the PC is late), so the replies pace the PC as the
controller's do. It carries the measured pose (FB_POSE, mm and A/B/C with A, C in [−π, π)),
posture flags 7/0, the measured joints (FB_JOINT in the first block), the command's c_count
and the timeout counter t_count. In a session the controller's time runs on without commands:
after two periods without one the arm holds for a period, and so on each period (counted in
t_count once MOVEs began), so a PC that waits (for the pedal, say) still sees time pass.
I/O requests go to a `TwinHand` (general outputs written, inputs and outputs read). END ends
the session: the arm holds, and the next NULL starts another.

The robot program's compliance (the cell file's ``program_stiffness``, set by ``Cmp`` before
``Mxt``) is the twin's stiffness mode from the session's first command on; without it the arm
is position-controlled.
"""

from __future__ import annotations

import logging
import select
import socket
import threading
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from hrca.cell.twin.twin_hand import TwinHand
from hrca.devices import RobotMode
from hrca.errors import DeviceError, UnreachablePoseError
from hrca.geometry import Pose
from hrca.hardware.melfa import abc_to_quaternion, quaternion_to_abc
from hrca.hardware.mxt import (
    PACKET_SIZE,
    Command,
    DataType,
    IoType,
    MxtBlock,
    MxtPacket,
    MxtPose,
    decode,
    encode,
)
from hrca.sim.robot import SimRobot

logger = logging.getLogger(__name__)

#: Posture flags the twin reports (FL1: right, above, non-flip, as FakeMelfa and the
#: RV-5AS's usual posture).
POSTURE_FLAGS = (7, 0)


class MxtTwinController:
    """A MELFA controller in Mxt whose arm is the twin's.

    Parameters
    ----------
    robot : SimRobot
        The twin's arm (its period is the controller's cycle).
    hand : TwinHand
        The hand on the controller's general I/O.
    lock : threading.Lock
        Held while the physics runs (shared with whoever reads the twin).
    port : int
        UDP port on 127.0.0.1 (0: any free one, see `port`).
    program_stiffness : array-like, shape (6,), optional
        The compliance the robot program sets up [N/m ×3, N·m/rad ×3].
    after_cycle : callable, optional
        Called after each command's physics, the lock held (e.g. the scripted person).
    on_session : callable, optional
        Called when a session begins (its first command after END or start).
    """

    def __init__(
        self,
        robot: SimRobot,
        hand: TwinHand,
        lock: threading.Lock,
        port: int = 0,
        program_stiffness: ArrayLike | None = None,
        after_cycle: Callable[[], None] | None = None,
        on_session: Callable[[], None] | None = None,
    ) -> None:
        self.robot = robot
        self.hand = hand
        self.lock = lock
        self.program_stiffness = (
            None if program_stiffness is None else np.asarray(program_stiffness, float)
        )
        self.after_cycle = after_cycle
        self.on_session = on_session
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(("127.0.0.1", int(port)))
        except OSError as error:
            self.sock.close()
            raise DeviceError(f"cannot serve Mxt on 127.0.0.1:{port}: {error}") from error
        self.port = self.sock.getsockname()[1]
        self.commands = 0
        self.idle_cycles = 0
        self.sessions = 0
        self._in_session = False
        self._moving = False
        self._t_count = 0
        self._due: float | None = None
        self._running = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Serve in a thread."""
        self._running.set()
        self._thread = threading.Thread(target=self._serve, daemon=True, name="mxt-twin")
        self._thread.start()

    def stop(self) -> None:
        """Stop serving and close the socket (the arm holds)."""
        self._running.clear()
        if self._thread is not None:
            self._thread.join(2.0)
        self.sock.close()

    def _serve(self) -> None:
        period = self.robot.period
        while self._running.is_set():
            wait = 0.05 if self._due is None else self._due + 2.0 * period - time.monotonic()
            ready, _, _ = select.select([self.sock], [], [], max(0.0, wait))
            if ready:
                try:
                    raw, address = self.sock.recvfrom(1024)
                except OSError:
                    return
                self._handle(raw, address)
            elif self._due is not None:
                self._idle()

    def _idle(self) -> None:
        """A period without a command in a session: the controller's time runs on, the arm
        holds (t_count counts it once MOVEs began)."""
        with self.lock:
            self._hold_cycle()
            if self.after_cycle is not None:
                self.after_cycle()
        self.idle_cycles += 1
        if self._moving:
            self._t_count = (self._t_count + 1) % 65536
        assert self._due is not None
        self._due = max(self._due + self.robot.period, time.monotonic() - self.robot.period)

    def _handle(self, raw: bytes, address) -> None:
        if len(raw) != PACKET_SIZE:
            logger.warning("Mxt: a command of %d bytes ignored", len(raw))
            return
        try:
            packet = decode(raw)
        except DeviceError as error:
            logger.warning("Mxt: %s", error)
            return
        received = time.monotonic()
        if packet.command is Command.END:
            with self.lock:
                self.robot.hold()
            self._in_session, self._moving, self._due = False, False, None
            return
        if not self._in_session:
            self._begin()
        io = self._io(packet)
        with self.lock:
            self._cycle(packet)
            if self.after_cycle is not None:
                self.after_cycle()
            reply = self._reply(packet, io)
        self.commands += 1
        due = received if self._due is None else max(received, self._due + self.robot.period)
        self._due = due
        wait = due - time.monotonic()
        if wait > 0.0:
            time.sleep(wait)
        try:
            self.sock.sendto(reply, address)
        except OSError as error:
            logger.warning("Mxt: cannot reply to %s: %s", address, error)

    def _begin(self) -> None:
        """A new session: the program's compliance on, the arm holding where it is."""
        self._in_session = True
        self.sessions += 1
        with self.lock:
            if self.program_stiffness is not None:
                self.robot.set_mode(RobotMode.STIFFNESS, self.program_stiffness)
            else:
                self.robot.set_mode(RobotMode.POSITION)
            self.robot.hold()
        if self.on_session is not None:
            self.on_session()

    def _cycle(self, packet: MxtPacket) -> None:
        """One control period of the twin for `packet`."""
        if packet.command is Command.MOVE:
            self._moving = True
            if packet.send_type is DataType.POSE and isinstance(packet.data, MxtPose):
                p = packet.data
                target = Pose(1e-3 * np.array([p.x, p.y, p.z]), abc_to_quaternion((p.a, p.b, p.c)))
                try:
                    self.robot.command(target)
                    return
                except UnreachablePoseError as error:
                    logger.warning("Mxt: target refused by the twin (%s)", error)
                    self.robot.hold()
                    return
            logger.warning("Mxt: MOVE of %s not served; the arm holds", packet.send_type.name)
        self._hold_cycle()

    def _hold_cycle(self) -> None:
        """One control period holding the measured pose."""
        self.robot.command(self.robot.hold().tool)

    def _io(self, packet: MxtPacket) -> tuple[int, int, int]:
        """Apply the command's I/O fields: (reply I/O type, bit_top, the 16 signals)."""
        if packet.send_io_type == IoType.OUT:
            self.hand.write(packet.bit_top, packet.bit_mask, packet.io_data)
        if packet.recv_io_type == IoType.OUT:
            return IoType.OUT, packet.bit_top, self.hand.outputs(packet.bit_top)
        if packet.recv_io_type == IoType.IN:
            return IoType.IN, packet.bit_top, self.hand.inputs(packet.bit_top)
        return IoType.NULL, 0, 0

    def _reply(self, packet: MxtPacket, io: tuple[int, int, int]) -> bytes:
        """The feedback of the twin now, answering `packet`."""
        state = self.robot.state()
        x, y, z = 1e3 * state.tool.position
        a, b, c = quaternion_to_abc(state.tool.quaternion)
        pose = MxtPose(x, y, z, a, b, c, 0.0, 0.0, *POSTURE_FLAGS)
        joints = (*(float(v) for v in state.joints), 0.0, 0.0)
        kind, bit_top, io_data = io
        reply = MxtPacket(
            packet.command,
            packet.send_type,
            DataType.FB_POSE,
            pose,
            send_io_type=kind,
            recv_io_type=kind,
            bit_top=bit_top,
            io_data=io_data,
            t_count=self._t_count,
            c_count=packet.c_count,
            blocks=(MxtBlock(DataType.FB_JOINT, joints), MxtBlock(), MxtBlock()),
        )
        return encode(reply, reply=True)
