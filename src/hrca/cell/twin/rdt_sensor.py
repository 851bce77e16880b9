"""The twin's wrist force/torque sensor behind an ATI Net F/T's RDT interface, on loopback:
what `hrca.hardware.netft.NetFTSensor` talks to when the cell file points it at
`hrca twin-server`.

A start request (0x0002) streams records to its sender at `rate` [Hz] of wall time (a sample
count other than 0 ends the stream after that many), stop (0x0000) ends it, and the software
bias (0x0042) takes the reading of that moment off every later record. Each record holds the
twin sensor's newest sample (`SimForceTorqueSensor`: the external wrench on the tool in the
sensor frame, with the sensor model's noise and bias) in counts, ``round(value × cpf)`` for
forces and ``× cpt`` for torques, and status 0 (or `SATURATED` where the sample is).
"""

from __future__ import annotations

import logging
import select
import socket
import threading
import time

import numpy as np

from hrca.errors import DeviceError
from hrca.hardware.netft import RDTCommand, RDTRecord, decode_request, encode_record
from hrca.sim.ft_sensor import SimForceTorqueSensor

logger = logging.getLogger(__name__)

#: The status word of a saturated sample (any non-zero status tells the driver so).
SATURATED = 0x00010000


class RDTTwinSensor:
    """A Net F/T streaming the twin's sensor.

    Parameters
    ----------
    sensor : SimForceTorqueSensor
        The twin's sensor (connected here).
    lock : threading.Lock
        Held while reading the twin (shared with its physics).
    rate : float
        Records per second [Hz].
    counts_per_force, counts_per_torque : float
        Counts per N and per N·m.
    port : int
        UDP port on 127.0.0.1 (0: any free one, see `port`).
    """

    def __init__(
        self,
        sensor: SimForceTorqueSensor,
        lock: threading.Lock,
        rate: float,
        counts_per_force: float,
        counts_per_torque: float,
        port: int = 0,
    ) -> None:
        self.sensor = sensor
        self.lock = lock
        self.rate = float(rate)
        self.scale = np.array([counts_per_force] * 3 + [counts_per_torque] * 3, dtype=float)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(("127.0.0.1", int(port)))
        except OSError as error:
            self.sock.close()
            raise DeviceError(f"cannot serve RDT on 127.0.0.1:{port}: {error}") from error
        self.port = self.sock.getsockname()[1]
        self.bias = np.zeros(6)
        self.sent = 0
        self._client = None
        self._remaining = 0
        self._sequence = 0
        self._running = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Serve in a thread."""
        self.sensor.connect()
        self._running.set()
        self._thread = threading.Thread(target=self._serve, daemon=True, name="rdt-twin")
        self._thread.start()

    def stop(self) -> None:
        """Stop streaming and close the socket."""
        self._running.clear()
        if self._thread is not None:
            self._thread.join(2.0)
        self.sock.close()

    def _reading(self) -> tuple[np.ndarray, bool]:
        with self.lock:
            wrench = self.sensor.read()
        return wrench.as_array(), wrench.saturated

    def _serve(self) -> None:
        period = 1.0 / self.rate
        next_record = time.monotonic()
        while self._running.is_set():
            wait = next_record - time.monotonic() if self._client is not None else 0.05
            ready, _, _ = select.select([self.sock], [], [], max(0.0, wait))
            if ready:
                try:
                    raw, address = self.sock.recvfrom(64)
                except OSError:
                    return
                self._request(raw, address)
                continue
            if self._client is None:
                next_record = time.monotonic()
                continue
            self._send()
            next_record += period
            if next_record < time.monotonic() - 0.1:
                next_record = time.monotonic()

    def _request(self, raw: bytes, address) -> None:
        try:
            command, count = decode_request(raw)
        except DeviceError as error:
            logger.warning("RDT: %s; ignored", error)
            return
        if command == RDTCommand.START_STREAMING:
            self._client, self._remaining = address, count
        elif command == RDTCommand.STOP:
            self._client = None
        elif command == RDTCommand.BIAS:
            self.bias = self._reading()[0]
        else:
            logger.warning("RDT: unknown command %#06x ignored", command)

    def _send(self) -> None:
        value, saturated = self._reading()
        counts = np.clip(np.rint((value - self.bias) * self.scale), -(2**31), 2**31 - 1)
        self._sequence = (self._sequence + 1) % (1 << 32)
        status = SATURATED if saturated else 0
        values = tuple(int(v) for v in counts)
        record = encode_record(RDTRecord(self._sequence, self._sequence, status, values))
        try:
            self.sock.sendto(record, self._client)
        except OSError as error:
            logger.warning("RDT: cannot send to %s: %s", self._client, error)
            self._client = None
            return
        self.sent += 1
        if self._remaining:
            self._remaining -= 1
            if self._remaining == 0:
                self._client = None
