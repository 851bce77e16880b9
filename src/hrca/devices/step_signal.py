"""The step signal (the foot pedal) that moves the collaborative task on."""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass

from hrca.devices.device import Device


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
