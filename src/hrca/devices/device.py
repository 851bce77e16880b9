"""A device's lifecycle (connect, close, context manager), and the clock control code runs on."""

from __future__ import annotations

from abc import ABC, abstractmethod
from types import TracebackType
from typing import Self


class Device(ABC):
    """A connect/close lifecycle, usable as a context manager (``with device: ...``)."""

    @abstractmethod
    def connect(self) -> None:
        """Open the connection; raises DeviceError if the device cannot be reached."""

    @abstractmethod
    def close(self) -> None:
        """Release the device (idempotent); a robot is left holding still."""

    def __enter__(self) -> Self:
        self.connect()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


class Clock(ABC):
    """Time as the control code sees it: simulated seconds in the twin, monotonic wall time
    on the real cell."""

    @abstractmethod
    def now(self) -> float:
        """Current time [s]."""

    @abstractmethod
    def sleep(self, duration: float) -> None:
        """Let `duration` [s] pass (in the twin: advance the simulation)."""
