"""Linux input events as bytes, and a pedal's events read from a socket.

An ``input_event`` record is what /dev/input/eventN delivers on a 64-bit Linux: struct
timeval (s64 seconds, s64 microseconds), u16 type, u16 code, s32 value, little-endian, 24
bytes. `SocketEvents` reads such records from a TCP stream on loopback (what
`hrca twin-server` serves for its pedal) and yields them as `InputEvent`, the same
attributes an evdev ``InputEvent`` has, so `hrca.hardware.pedal.EvdevPedal` reads and
debounces them as it does a device's.
"""

from __future__ import annotations

import select
import socket
import struct
import threading
from collections.abc import Iterator
from dataclasses import dataclass

from hrca.errors import DeviceError

_RECORD = struct.Struct("<qqHHi")
#: Size of one input_event record [bytes].
RECORD_SIZE = _RECORD.size
#: Event types and the SYN_REPORT code (linux/input-event-codes.h).
EV_SYN, EV_KEY, SYN_REPORT = 0, 1, 0
_POLL = 0.1


@dataclass(frozen=True)
class InputEvent:
    """One input event: its kernel time (`sec` [s], `usec` [µs]), `type`, `code`, `value`."""

    sec: int
    usec: int
    type: int
    code: int
    value: int

    def timestamp(self) -> float:
        """The event's time [s]."""
        return self.sec + self.usec * 1e-6


def encode_event(event: InputEvent) -> bytes:
    """The 24 bytes of `event`."""
    return _RECORD.pack(event.sec, event.usec, event.type, event.code, event.value)


def decode_event(raw: bytes) -> InputEvent:
    """The event of one record.

    Raises
    ------
    DeviceError
        If it is not 24 bytes.
    """
    if len(raw) != RECORD_SIZE:
        raise DeviceError(f"malformed input_event: {RECORD_SIZE} bytes expected, got {len(raw)}")
    return InputEvent(*_RECORD.unpack(raw))


def key_event(code: int, value: int, moment: float) -> tuple[InputEvent, InputEvent]:
    """A key's change (`value` 1 down, 0 up) at `moment` [s] and its SYN_REPORT."""
    sec = int(moment)
    usec = min(999_999, round((moment - sec) * 1e6))
    return InputEvent(sec, usec, EV_KEY, code, value), InputEvent(sec, usec, EV_SYN, SYN_REPORT, 0)


class SocketEvents:
    """The input events of a TCP stream of input_event records, until `close`.

    Parameters
    ----------
    host, port
        Where the events are served.
    timeout : float
        How long connecting may take [s].

    Raises
    ------
    DeviceError
        If nothing serves there.
    """

    def __init__(self, host: str, port: int, timeout: float = 2.0) -> None:
        self.description = f"the pedal events at {host}:{port}"
        try:
            self.sock = socket.create_connection((host, int(port)), timeout=timeout)
        except OSError as error:
            raise DeviceError(f"cannot reach {self.description}: {error}") from error
        self._closed = threading.Event()

    def __iter__(self) -> Iterator[InputEvent]:
        buffer = b""
        while not self._closed.is_set():
            ready, _, _ = select.select([self.sock], [], [], _POLL)
            if not ready or self._closed.is_set():
                continue
            chunk = self.sock.recv(4096)
            if not chunk:
                raise OSError(f"{self.description} closed the connection")
            buffer += chunk
            while len(buffer) >= RECORD_SIZE:
                yield decode_event(buffer[:RECORD_SIZE])
                buffer = buffer[RECORD_SIZE:]

    def close(self) -> None:
        """Stop reading and close the connection."""
        self._closed.set()
        self.sock.close()
