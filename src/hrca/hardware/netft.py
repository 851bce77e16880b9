"""The ATI Net F/T over RDT (raw data transfer): UDP port 49152, big-endian.

A request is u16 0x1234, u16 command (0 stop, 2 start streaming, 0x42 software bias), u32
sample count (0: endless). The sensor then streams records of 36 bytes: u32 rdt_sequence,
u32 ft_sequence, u32 status, 6 × i32 counts (Fx, Fy, Fz, Tx, Ty, Tz); force = counts /
counts_per_force [N], torque = counts / counts_per_torque [N·m], both from the sensor's
calibration (its web page lists them). A non-zero status word means the sensor reports a
problem (a saturated gauge among them): such a sample is flagged saturated, so the KTC stops.
"""

from __future__ import annotations

import contextlib
import enum
import socket
import struct
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.devices import Clock
from hrca.errors import DeviceError
from hrca.geometry import Pose
from hrca.hardware.wrench_stream import StreamedForceTorqueSensor, WrenchSample
from hrca.validation import positive_float

#: UDP port of RDT.
RDT_PORT = 49152
#: Header of every RDT request.
RDT_HEADER = 0x1234
_REQUEST = struct.Struct(">HHI")
_RECORD = struct.Struct(">III6i")
#: Size of one RDT record [bytes].
RECORD_SIZE = _RECORD.size


class RDTCommand(enum.IntEnum):
    """RDT request commands."""

    STOP = 0
    START_STREAMING = 2
    BIAS = 0x42


@dataclass(frozen=True)
class RDTRecord:
    """One RDT record.

    Parameters
    ----------
    rdt_sequence : int
        The record's sequence number (u32).
    ft_sequence : int
        The sensor's internal sample number (u32).
    status : int
        The status word (non-zero: the sensor reports a problem).
    counts : tuple of int, (6,)
        Raw counts Fx, Fy, Fz, Tx, Ty, Tz.
    """

    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: tuple[int, int, int, int, int, int]


def encode_request(command: RDTCommand, sample_count: int = 0) -> bytes:
    """The 8 bytes of a request (`sample_count` 0: endless)."""
    return _REQUEST.pack(RDT_HEADER, command, sample_count)


def encode_record(record: RDTRecord) -> bytes:
    """The 36 bytes of `record` (as the sensor sends it).

    Raises
    ------
    DeviceError
        If a field is out of its range (u32 sequences and status, i32 counts) or there are
        not 6 counts.
    """
    if len(record.counts) != 6:
        raise DeviceError(f"an RDT record holds 6 counts, got {len(record.counts)}")
    try:
        return _RECORD.pack(record.rdt_sequence, record.ft_sequence, record.status, *record.counts)
    except struct.error as error:
        raise DeviceError(f"cannot encode RDT record {record}: {error}") from error


def decode_record(raw: bytes) -> RDTRecord:
    """Parse one record.

    Raises
    ------
    DeviceError
        If it is not 36 bytes.
    """
    if len(raw) != RECORD_SIZE:
        raise DeviceError(f"malformed RDT record: {RECORD_SIZE} bytes expected, got {len(raw)}")
    rdt_sequence, ft_sequence, status, *counts = _RECORD.unpack(raw)
    return RDTRecord(rdt_sequence, ft_sequence, status, tuple(counts))


def decode_request(raw: bytes) -> tuple[int, int]:
    """The (command, sample count) of a request (what the sensor reads).

    Raises
    ------
    DeviceError
        If it is not 8 bytes or its header is not 0x1234.
    """
    if len(raw) != _REQUEST.size:
        raise DeviceError(f"malformed RDT request: {_REQUEST.size} bytes expected, got {len(raw)}")
    header, command, count = _REQUEST.unpack(raw)
    if header != RDT_HEADER:
        raise DeviceError(
            f"malformed RDT request: header {RDT_HEADER:#06x} expected, got {header:#06x}"
        )
    return command, count


class RDTSource:
    """The RDT stream of one Net F/T, as a `WrenchSource`.

    Parameters
    ----------
    host : str
        Sensor address.
    counts_per_force, counts_per_torque : float
        Calibration: counts per N and per N·m.
    port : int
        Sensor UDP port.
    """

    def __init__(
        self, host: str, counts_per_force: float, counts_per_torque: float, port: int = RDT_PORT
    ) -> None:
        self.address = (host, int(port))
        self._scale = 1.0 / np.array(
            [positive_float("counts_per_force", counts_per_force)] * 3
            + [positive_float("counts_per_torque", counts_per_torque)] * 3
        )
        self.description = f"the Net F/T at {host}:{port}"
        self._socket: socket.socket | None = None

    def open(self) -> None:
        """Open the socket and ask for an endless stream.

        Raises
        ------
        DeviceError
            If the sensor cannot be reached.
        """
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.connect(self.address)
            sock.send(encode_request(RDTCommand.START_STREAMING, 0))
        except OSError as error:
            raise DeviceError(f"cannot reach {self.description}: {error}") from error
        self._socket = sock

    def request(self, command: RDTCommand) -> None:
        """Send one request (e.g. BIAS).

        Raises
        ------
        DeviceError
            If the source is not open.
        """
        if self._socket is None:
            raise DeviceError(f"{self.description} is not connected")
        self._socket.send(encode_request(command, 0))

    def receive(self, timeout: float) -> WrenchSample | None:
        """The next record as a sample, or None after `timeout` [s].

        Raises
        ------
        OSError
            If the socket is closed or the link fails; a refused connection (the sensor's
            host answers, nothing listens on the port) says what to check.
        """
        if self._socket is None:
            raise OSError("the RDT socket is closed")
        self._socket.settimeout(timeout)
        try:
            raw = self._socket.recv(512)
        except TimeoutError:
            return None
        except ConnectionRefusedError as error:
            raise ConnectionRefusedError(
                f"connection refused: is {self.description} on, and is its RDT interface "
                "enabled (the sensor's web page)?"
            ) from error
        record = decode_record(raw)
        wrench: NDArray = np.array(record.counts, dtype=np.float64) * self._scale
        return WrenchSample(wrench, record.status, record.rdt_sequence, record.status != 0)

    def close(self) -> None:
        """Ask the sensor to stop streaming and close the socket."""
        if self._socket is None:
            return
        with contextlib.suppress(OSError):
            self._socket.send(encode_request(RDTCommand.STOP, 0))
        self._socket.close()
        self._socket = None


class NetFTSensor(StreamedForceTorqueSensor):
    """An ATI Net F/T as a `ForceTorqueSensor`.

    `tare` is a software bias like the twin's, `bias_sensor` the sensor's own (RDT 0x42).

    Parameters
    ----------
    host : str
        Sensor address.
    counts_per_force, counts_per_torque : float
        Calibration [counts/N], [counts/(N·m)].
    rate : float
        RDT output rate configured on the sensor [Hz].
    T_tool_sensor : Pose
        Sensor frame in the tool frame.
    force_range, torque_range : float
        Calibrated range per axis [N], [N·m].
    port : int
        Sensor UDP port.
    clock : Clock, optional
        Stamps arrivals (share it with the robot).
    """

    def __init__(
        self,
        host: str,
        counts_per_force: float,
        counts_per_torque: float,
        rate: float,
        T_tool_sensor: Pose,
        force_range: float,
        torque_range: float,
        port: int = RDT_PORT,
        clock: Clock | None = None,
    ) -> None:
        self.rdt = RDTSource(host, counts_per_force, counts_per_torque, port)
        super().__init__(self.rdt, rate, T_tool_sensor, force_range, torque_range, clock)

    def bias_sensor(self) -> None:
        """Zero the sensor itself (RDT software bias): later samples read relative to now."""
        self.rdt.request(RDTCommand.BIAS)
