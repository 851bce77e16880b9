"""A wrist F/T sensor fed by a stream of samples: a `WrenchSource` (the wire protocol: ATI
RDT, or a robot controller relaying its own sensor) and a receive thread that keeps the
latest sample, stamps it with the hrca clock, and tells staleness and saturation.

Staleness shows in `Wrench.time` (the time the sample arrived), which the KTC compares with
the robot state's time. Saturation is the source's own flag (a status word) or a reading at
the configured range.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from hrca.devices import Clock, ForceTorqueSensor, Wrench
from hrca.errors import DeviceError, InvalidInputError
from hrca.geometry import Pose
from hrca.hardware.clock import WallClock
from hrca.validation import positive_float

logger = logging.getLogger(__name__)

_COUNTER = 1 << 32
_POLL = 0.05


@dataclass(frozen=True)
class WrenchSample:
    """One sample as a source delivers it.

    Parameters
    ----------
    wrench : numpy.ndarray, (6,)
        Force and torque, sensor frame [N ×3, N·m ×3].
    status : int
        The source's status word.
    sequence : int or None
        Its sequence number (u32; None if the source has none).
    saturated : bool
        Whether the source flags it saturated.
    """

    wrench: NDArray
    status: int = 0
    sequence: int | None = None
    saturated: bool = False


class WrenchSource(Protocol):
    """The wire side of a streamed F/T sensor."""

    #: Where it reads from, for messages.
    description: str

    def open(self) -> None:
        """Connect and start the stream.

        Raises
        ------
        DeviceError
            If it cannot.
        """

    def receive(self, timeout: float) -> WrenchSample | None:
        """The next sample, or None after `timeout` [s] without one.

        Raises
        ------
        DeviceError
            For data that does not parse (the stream goes on).
        OSError
            When the link is gone.
        """

    def close(self) -> None:
        """Stop the stream and disconnect (idempotent)."""


@dataclass(frozen=True)
class StreamStatistics:
    """Stream figures since `connect`.

    Parameters
    ----------
    samples : int
        Samples kept.
    dropped : int
        Samples missing (gaps in the sequence).
    duplicated, reordered : int
        Samples ignored as repeated or out of order.
    malformed : int
        Samples rejected (did not parse).
    saturated : int
        Saturated samples.
    status : int
        The last status word.
    """

    samples: int
    dropped: int
    duplicated: int
    reordered: int
    malformed: int
    saturated: int
    status: int


class StreamedForceTorqueSensor(ForceTorqueSensor):
    """A `ForceTorqueSensor` on a `WrenchSource`.

    Parameters
    ----------
    source : WrenchSource
        The wire side: where the samples come from.
    rate : float
        The rate the sensor streams at [Hz] (as configured on the sensor).
    T_tool_sensor : Pose
        The sensor frame in the tool frame.
    force_range, torque_range : float
        Measuring range per axis [N], [N·m]; a reading at or beyond it is saturated.
    clock : Clock, optional
        Stamps arrivals (share it with the robot).
    first_sample_timeout : float
        How long `connect` waits for the first sample [s].
    history : int
        Samples kept for `tare`.
    """

    def __init__(
        self,
        source: WrenchSource,
        rate: float,
        T_tool_sensor: Pose,
        force_range: float,
        torque_range: float,
        clock: Clock | None = None,
        first_sample_timeout: float = 1.0,
        history: int = 4096,
    ) -> None:
        self.source = source
        self._rate = positive_float("rate", rate)
        self._T_tool_sensor = T_tool_sensor
        self._range = np.array(
            [positive_float("force_range", force_range)] * 3
            + [positive_float("torque_range", torque_range)] * 3
        )
        self.clock = clock or WallClock()
        self.first_sample_timeout = positive_float("first_sample_timeout", first_sample_timeout)
        self._samples: deque[tuple[float, NDArray, bool]] = deque(maxlen=int(history))
        self._arrived = threading.Condition()
        self._tare = np.zeros(6)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._reset()

    def _reset(self) -> None:
        self._samples.clear()
        self._received = 0
        self._sequence: int | None = None
        self._counts = dict.fromkeys(
            ("dropped", "duplicated", "reordered", "malformed", "saturated"), 0
        )
        self._status = 0
        self._failure: str | None = None
        self.last_error: str | None = None

    @property
    def rate(self) -> float:
        """Sample rate [Hz]."""
        return self._rate

    @property
    def T_tool_sensor(self) -> Pose:
        """Pose of the sensor frame in the tool frame."""
        return self._T_tool_sensor

    def connect(self) -> None:
        """Open the source, start the receive thread and wait for the first sample.

        Raises
        ------
        DeviceError
            If the source cannot be opened or sends nothing within `first_sample_timeout`.
        """
        if self._thread is not None:
            return
        self._reset()
        self.source.open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._receive_loop, daemon=True, name="ft-stream")
        self._thread.start()
        with self._arrived:
            self._arrived.wait_for(
                lambda: self._samples or self._failure, timeout=self.first_sample_timeout
            )
        if not self._samples:
            reason = self._failure or self.last_error or "nothing arrived"
            self.close()
            raise DeviceError(
                f"no F/T sample from {self.source.description} within "
                f"{self.first_sample_timeout:g} s ({reason})"
            )

    def close(self) -> None:
        """Stop the receive thread and the source."""
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._thread = None
        self.source.close()

    def _receive_loop(self) -> None:
        while not self._stop.is_set():
            try:
                sample = self.source.receive(_POLL)
            except DeviceError as error:
                self._counts["malformed"] += 1
                self.last_error = str(error)
                logger.warning("F/T sample rejected: %s", error)
                continue
            except OSError as error:
                self._failure = f"the stream from {self.source.description} failed: {error}"
                logger.error(self._failure)
                with self._arrived:
                    self._arrived.notify_all()
                return
            if sample is not None:
                self._keep(sample)

    def _keep(self, sample: WrenchSample) -> None:
        now = self.clock.now()
        if sample.sequence is not None and self._sequence is not None:
            step = (sample.sequence - self._sequence) % _COUNTER
            if step == 0:
                self._counts["duplicated"] += 1
                return
            if step >= _COUNTER // 2:
                self._counts["reordered"] += 1
                return
            self._counts["dropped"] += step - 1
        if sample.sequence is not None:
            self._sequence = sample.sequence
        wrench = np.asarray(sample.wrench, dtype=np.float64)
        saturated = bool(
            sample.saturated
            or not np.all(np.isfinite(wrench))
            or np.any(np.abs(wrench) >= self._range)
        )
        self._counts["saturated"] += saturated
        self._status = sample.status
        with self._arrived:
            self._samples.append((now, wrench, saturated))
            self._received += 1
            self._arrived.notify_all()

    def read(self) -> Wrench:
        """The latest sample less the tare bias; its time is when it arrived [s].

        Raises
        ------
        DeviceError
            If the sensor is not connected, or its stream has failed.
        """
        if self._thread is None:
            raise DeviceError("the F/T sensor is not connected; call connect() first")
        if self._failure is not None:
            raise DeviceError(self._failure)
        time, raw, saturated = self._samples[-1]
        value = raw - self._tare
        return Wrench(time, value[:3], value[3:], saturated)

    def tare(self, n_samples: int = 50) -> Wrench:
        """Average the next `n_samples` samples and subtract that bias from later readings.

        Returns
        -------
        Wrench
            The bias, sensor frame.

        Raises
        ------
        InvalidInputError
            If `n_samples` is not in 1 … history.
        DeviceError
            If they do not arrive in twice the time they take at `rate`, plus 1 s.
        """
        if not 1 <= n_samples <= (self._samples.maxlen or 0):
            raise InvalidInputError(
                f"tare needs 1 to {self._samples.maxlen} samples, got {n_samples}"
            )
        if self._thread is None:
            raise DeviceError("the F/T sensor is not connected; call connect() first")
        with self._arrived:
            target = self._received + n_samples
            if (
                not self._arrived.wait_for(
                    lambda: self._received >= target or self._failure,
                    timeout=2.0 * n_samples / self._rate + 1.0,
                )
                or self._failure
            ):
                raise DeviceError(
                    f"tare: {n_samples} samples did not arrive from {self.source.description}"
                    + (f" ({self._failure})" if self._failure else "")
                )
            recent = np.array([raw for _, raw, _ in list(self._samples)[-n_samples:]])
        self._tare = recent.mean(axis=0)
        return Wrench(self._samples[-1][0], self._tare[:3].copy(), self._tare[3:].copy())

    def statistics(self) -> StreamStatistics:
        """Stream figures since `connect`."""
        return StreamStatistics(samples=self._received, status=self._status, **self._counts)
