"""The UDP link of MELFA real-time external control (Mxt): one command packet per cycle, the
controller's reply to it, and the bookkeeping of both.

`MxtLink.connect` opens a UDP socket to the controller and sends NULL commands until it
answers; `MxtLink.cycle` then sends one command packet (`hrca.hardware.mxt`) with a counter
(`c_count`) one larger than the last, asks for the measured pose (FB_POSE) in the data field
and the measured joints (FB_JOINT) in the first extra block, and waits for the reply;
`MxtLink.close` sends END. What the commands mean (units, targets, limits) is the robot's
business (`hrca.hardware.melfa`).

Reply bookkeeping, by the reply's counter (which the controller is taken to echo from the
command it answers): a reply to this cycle's command ends the cycle; none within
`reply_timeout` (two periods) counts the cycle as *lost*; a reply to an earlier command that
still comes is *late* (its feedback is used if it is the newest); one whose counter was seen
already is *duplicated*, one older than the newest seen is *reordered* (both ignored); one
that does not parse is *malformed* (ignored, its error kept in `last_error`). `max_lost`
lost cycles in a row stop the link: DeviceError, and nothing more is sent but END.

I/O: `request_io` puts one I/O request (`IoRequest`: write general outputs, read inputs or
outputs) into the next command packet; each feedback holds the I/O part of its reply
(`IoReading`), so a hand's outputs are set and its check inputs read without a second channel
(`hrca.hardware.melfa_hand`).
"""

from __future__ import annotations

import logging
import socket
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.devices import Clock
from hrca.errors import DeviceError, InvalidInputError
from hrca.hardware.clock import WallClock
from hrca.hardware.mxt import (
    MXT_PORT,
    Command,
    Data,
    DataType,
    IoType,
    MxtBlock,
    MxtPacket,
    MxtPose,
    decode,
    encode,
)
from hrca.validation import positive_float

logger = logging.getLogger(__name__)

_COUNTER = 1 << 32
_TIMER = 1 << 16
_U16 = 1 << 16
_RECEIVE_BYTES = 1024
_HISTORY = 1 << 18


def _newer(a: int, b: int) -> bool:
    """Whether counter a comes after b (serial arithmetic on u32)."""
    return 0 < (a - b) % _COUNTER < _COUNTER // 2


@dataclass(frozen=True)
class MxtStatistics:
    """Link figures since `MxtLink.connect`.

    Parameters
    ----------
    cycles : int
        Command packets sent (END not counted).
    answered : int
        Cycles whose own reply came within the reply timeout.
    lost, late, duplicated, reordered, malformed : int
        Replies as in the module docstring.
    missed_cycles : int
        Periods skipped between two sends (a send interval of n periods counts n − 1).
    controller_timeouts : int
        Increase of the controller's timeout counter (`t_count`).
    cycle_p50, cycle_p99, cycle_max : float
        Send interval statistics [s] (NaN before two sends).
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
    """The I/O fields of one command packet.

    Parameters
    ----------
    bit_top : int
        First signal number of the 16 the request addresses (0…65535).
    write : IoType
        OUT to write general outputs, NULL to write none.
    mask : int
        The bits (bit i = signal bit_top + i) to write (0…65535).
    data : int
        Their states (0…65535).
    read : IoType
        Which 16 signals from `bit_top` the reply shall carry: IN, OUT or NULL (none).

    Raises
    ------
    InvalidInputError
        If a number is outside 0…65535 or `write` is IN.
    """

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
    """The I/O part of a reply.

    Parameters
    ----------
    kind : IoType
        Which signals it holds (NULL when its command asked for none).
    bit_top : int
        First signal number.
    data : int
        The 16 signals' states, bit i = signal bit_top + i.
    """

    kind: IoType
    bit_top: int
    data: int

    def bit(self, signal: int) -> bool | None:
        """State of `signal`, or None if the reading does not cover it."""
        offset = signal - self.bit_top
        covered = self.kind is not IoType.NULL and 0 <= offset < 16
        return bool(self.data >> offset & 1) if covered else None


@dataclass(frozen=True, eq=False)
class MxtFeedback:
    """One accepted reply, as the controller sends it (no unit conversion).

    Parameters
    ----------
    time : float
        Clock time at which the reply was read [s].
    counter : int
        Its counter: the command it answers.
    pose : MxtPose
        Measured tool pose: x, y, z [mm], a, b, c [rad], l1, l2, posture flags.
    joints : ndarray, shape (8,)
        Measured joints J1…J8 [rad].
    io : IoReading
        The I/O part of the reply.
    gap : int
        Counter steps since the reply accepted before this one (0 for the first since
        `MxtLink.connect`).
    previous_joints : ndarray, shape (8,), optional
        The joints of the reply accepted before this one [rad] (None for the first).
    """

    time: float
    counter: int
    pose: MxtPose
    joints: NDArray
    io: IoReading
    gap: int = 0
    previous_joints: NDArray | None = None


class MxtLink:
    """The Mxt link to a MELFA controller.

    Parameters
    ----------
    host : str
        Controller address.
    period : float
        The controller's Mxt cycle [s].
    port : int
        Controller UDP port (10000).
    max_lost : int
        Lost cycles in a row that stop the link.
    reply_timeout : float, optional
        How long to wait for a reply [s] (default two periods).
    connect_timeout : float
        How long `connect` waits for the controller's first reply [s].
    clock : Clock, optional
        Time stamps of the feedback (wall clock by default).
    local_port : int
        UDP port to send from (0: any).
    """

    def __init__(
        self,
        host: str,
        period: float,
        port: int = MXT_PORT,
        max_lost: int = 5,
        reply_timeout: float | None = None,
        connect_timeout: float = 1.0,
        clock: Clock | None = None,
        local_port: int = 0,
    ) -> None:
        self.address = (host, int(port))
        self.period = positive_float("period", period)
        if max_lost < 1:
            raise InvalidInputError(f"max_lost must be ≥ 1, got {max_lost}")
        self.max_lost = int(max_lost)
        self.reply_timeout = positive_float(
            "reply_timeout", 2.0 * self.period if reply_timeout is None else reply_timeout
        )
        self.connect_timeout = positive_float("connect_timeout", connect_timeout)
        self.clock = clock or WallClock()
        self.local_port = int(local_port)
        self._socket: socket.socket | None = None
        self._reset()

    def _reset(self) -> None:
        self._counter = 0
        self._feedback: MxtFeedback | None = None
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
        self._last_send: float | None = None
        self._intervals: deque[float] = deque(maxlen=_HISTORY)

    @property
    def connected(self) -> bool:
        """Whether the socket is open (from `connect` until `close`)."""
        return self._socket is not None

    @property
    def fault(self) -> str | None:
        """Why the link stopped (`max_lost` lost cycles in a row), or None."""
        return self._fault

    @property
    def feedback(self) -> MxtFeedback | None:
        """The newest accepted reply since `connect` (kept after `close`), or None."""
        return self._feedback

    def __enter__(self) -> MxtLink:
        self.connect()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def connect(self) -> None:
        """Open the UDP socket and send NULL commands until the controller answers (its reply
        is the first `feedback`); the figures start afresh. Does nothing while connected.

        Raises
        ------
        DeviceError
            If the socket cannot be opened or no valid reply comes within `connect_timeout`.
        """
        if self._socket is not None:
            return
        self._reset()
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind(("", self.local_port))
            sock.connect(self.address)
        except OSError as error:
            raise DeviceError(f"cannot open the Mxt link to {self.address}: {error}") from error
        self._socket = sock
        deadline = time.monotonic() + self.connect_timeout
        while self._feedback is None and time.monotonic() < deadline:
            self._exchange(Command.NULL, DataType.NULL, None, count_lost=False)
        if self._feedback is None:
            self._socket = None
            sock.close()
            detail = f" (last error: {self.last_error})" if self.last_error else ""
            raise DeviceError(
                f"no reply from the MELFA controller at {self.address[0]}:{self.address[1]} "
                f"within {self.connect_timeout:g} s; is the robot program running Mxt?{detail}"
            )
        logger.info("Mxt link to %s:%d open", *self.address)

    def close(self) -> None:
        """Send END (the robot program leaves Mxt and the arm holds) and close the socket."""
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

    def request_io(self, request: IoRequest) -> None:
        """Send `request` with the next command packet (one packet; a later request made
        before it is sent replaces it).

        Raises
        ------
        InvalidInputError
            If `request` is not an IoRequest.
        """
        if not isinstance(request, IoRequest):
            raise InvalidInputError(f"request_io needs an IoRequest, got {request!r}")
        self._io_request = request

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

    def cycle(self, command: Command, send_type: DataType, data: Data) -> MxtFeedback:
        """Send one command packet (with the pending I/O request) and wait for its reply or
        `reply_timeout`.

        Parameters
        ----------
        command : Command
            What the packet asks (MOVE, or NULL to keep the link alive).
        send_type : DataType
            What `data` holds (POSE, JOINT, …; NULL with no data).
        data : MxtPose or tuple of float or None
            The target as the controller speaks it (mm, rad).

        Returns
        -------
        MxtFeedback
            The newest feedback (an older one when this cycle's reply was lost).

        Raises
        ------
        DeviceError
            If the link is not open, or has stopped (`max_lost` lost cycles in a row, this
            cycle's included).
        """
        if self._socket is None:
            raise DeviceError(
                f"the Mxt link to {self.address[0]}:{self.address[1]} is not open; call "
                "connect() first"
            )
        if self._fault is not None:
            raise DeviceError(f"the MELFA robot has stopped: {self._fault}")
        self._exchange(command, send_type, data, count_lost=True)
        assert self._feedback is not None  # connect waited for the first reply
        return self._feedback

    def _exchange(
        self, command: Command, send_type: DataType, data: Data, count_lost: bool
    ) -> None:
        """Send one command and wait for its reply (or `reply_timeout`); `count_lost`: a
        missing reply counts as lost (not while `connect` waits for the first one)."""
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
            if self._feedback is not None and not _newer(number, self._feedback.counter):
                kind = "duplicated" if number == self._feedback.counter else "reordered"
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
        """The measured pose and joints (8,) of a reply.

        Raises
        ------
        DeviceError
            If the reply does not hold FB_POSE in its data and FB_JOINT in its first block.
        """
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

    def _accept(self, reply: MxtPacket, pose: MxtPose, joints: NDArray) -> None:
        """Make `reply` the newest feedback and count the controller's timeouts."""
        now = self.clock.now()
        if self._timer_start is None:
            self._timer_start = reply.t_count
        else:
            self._timeouts += (reply.t_count - self._timer_start) % _TIMER
            self._timer_start = reply.t_count
        kind = reply.send_io_type if reply.send_io_type in tuple(IoType) else IoType.NULL
        io = IoReading(IoType(kind), reply.bit_top, reply.io_data)
        previous = self._feedback
        if previous is None:
            self._feedback = MxtFeedback(now, reply.c_count, pose, joints, io)
        else:
            gap = (reply.c_count - previous.counter) % _COUNTER
            self._feedback = MxtFeedback(now, reply.c_count, pose, joints, io, gap, previous.joints)
