"""The step signal (the foot pedal) that moves the collaborative task on."""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass

from hrca.devices.device import Clock, Device


@dataclass(frozen=True)
class StepEvent:
    """A press of the step signal (foot pedal) at time [s]."""

    time: float


class StepSignal(Device):
    """The foot pedal that moves the collaborative task to its next step."""

    @abstractmethod
    def poll(self) -> StepEvent | None:
        """The oldest press not yet taken, or None."""

    @abstractmethod
    def wait(self, timeout: float) -> StepEvent | None:
        """Wait up to `timeout` [s] for a press; None if none came."""


#: Presses closer than this to the last one taken are one press [s].
DOUBLE_PRESS = 0.5


class SinglePresses(StepSignal):
    """`signal` with every press closer than `interval` [s] to the last one taken dropped:
    a switch's bounce, or a second press meant as the same one, would otherwise end the next
    step as soon as it begins (a demonstration ended as it starts; a hold released before
    the parts are on). `clock` times the waits. Connecting and closing stay with `signal`'s
    owner."""

    def __init__(self, signal: StepSignal, clock: Clock, interval: float = DOUBLE_PRESS) -> None:
        self.signal, self.clock, self.interval = signal, clock, interval
        self._last = float("-inf")

    def connect(self) -> None:
        """`signal` is connected with the cell's devices."""

    def close(self) -> None:
        """`signal` is closed with the cell's devices."""

    def _single(self, event: StepEvent | None) -> StepEvent | None:
        if event is None or event.time - self._last < self.interval:
            return None
        self._last = event.time
        return event

    def poll(self) -> StepEvent | None:
        """The oldest press not yet taken that is not a repeat, or None."""
        while (event := self.signal.poll()) is not None:
            if self._single(event) is not None:
                return event
        return None

    def wait(self, timeout: float) -> StepEvent | None:
        """Wait up to `timeout` [s] for a press that is not a repeat."""
        end = self.clock.now() + timeout
        while (event := self.poll()) is None and (left := end - self.clock.now()) > 0:
            event = self._single(self.signal.wait(left))
            if event is not None:
                return event
        return event
