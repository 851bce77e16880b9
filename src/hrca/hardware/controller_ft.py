"""A wrist F/T sensor read through the robot controller, such as the Mitsubishi 1F-FS001 on
a MELFA: the sensor is wired to the controller, and a robot program (in a second task slot,
beside the one running Mxt) prints the MELFA variable ``P_FsCurD`` to the PC over TCP every
few milliseconds. docs/real-cell.md gives that program.

``Print`` writes a position variable as ``(Fx,Fy,Fz,Mx,My,Mz,L1,L2)(FL1,FL2)`` ended by CR;
the first six numbers are the reading [N, N·m] in the frame the controller's force sense
settings give (describe that frame as T_tool_sensor). The sensor is a
`StreamedForceTorqueSensor` on a `MelfaPrintSource`; other controllers or programs plug in
as another `WrenchSource`.
"""

from __future__ import annotations

import re
import socket

import numpy as np
from numpy.typing import NDArray

from hrca.errors import DeviceError
from hrca.hardware.wrench_stream import WrenchSample

_GROUP = re.compile(r"\(([^()]*)\)")
_LINE_END = re.compile(rb"[\r\n]")
_MAX_LINE = 4096


def parse_position_line(line: str) -> NDArray:
    """The first six numbers (6,) of a printed MELFA position ``(x,y,z,a,b,c,…)(…)``.

    Raises
    ------
    DeviceError
        If the line has no parenthesised group of at least six numbers.
    """
    group = _GROUP.search(line)
    try:
        values = [float(v) for v in group.group(1).split(",")] if group else []
    except ValueError:
        values = []
    if len(values) < 6:
        raise DeviceError(f"malformed P_FsCurD line {line!r}: expected (Fx,Fy,Fz,Mx,My,Mz,…)(…)")
    return np.array(values[:6])


class MelfaPrintSource:
    """Lines of ``P_FsCurD`` printed by a MELFA program, read over TCP, as a `WrenchSource`.

    Parameters
    ----------
    host : str
        The controller's address.
    port : int
        The port its program prints to (the controller listens; the PC connects).
    force_scale, torque_scale : float
        Factors from the printed numbers to N and N·m.
    connect_timeout : float
        How long to wait for the TCP connection [s].
    """

    def __init__(
        self,
        host: str,
        port: int,
        force_scale: float = 1.0,
        torque_scale: float = 1.0,
        connect_timeout: float = 2.0,
    ) -> None:
        self.address = (host, int(port))
        self._scale = np.array([force_scale] * 3 + [torque_scale] * 3, dtype=np.float64)
        self.connect_timeout = connect_timeout
        self.description = f"the robot controller at {host}:{port} (P_FsCurD)"
        self._socket: socket.socket | None = None
        self._buffer = b""

    def open(self) -> None:
        """Connect to the controller's port.

        Raises
        ------
        DeviceError
            If the controller cannot be reached.
        """
        try:
            self._socket = socket.create_connection(self.address, timeout=self.connect_timeout)
        except OSError as error:
            raise DeviceError(f"cannot reach {self.description}: {error}") from error
        self._buffer = b""

    def receive(self, timeout: float) -> WrenchSample | None:
        """The next complete line as a sample, or None after `timeout` [s].

        Raises
        ------
        DeviceError
            If a line does not parse, or is longer than the longest line there can be.
        OSError
            If the connection is closed or gone.
        """
        if self._socket is None:
            raise OSError("the P_FsCurD connection is closed")
        while (match := _LINE_END.search(self._buffer)) is None:
            if len(self._buffer) > _MAX_LINE:
                self._buffer = b""
                raise DeviceError(f"no line end in {_MAX_LINE} bytes from {self.description}")
            self._socket.settimeout(timeout)
            try:
                chunk = self._socket.recv(4096)
            except TimeoutError:
                return None
            if not chunk:
                raise ConnectionError("the controller closed the connection")
            self._buffer += chunk
        line = self._buffer[: match.start()].decode("ascii", errors="replace").strip()
        self._buffer = self._buffer[match.end() :]
        if not line:
            return None
        return WrenchSample(parse_position_line(line) * self._scale)

    def close(self) -> None:
        """Close the connection."""
        if self._socket is not None:
            self._socket.close()
            self._socket = None
