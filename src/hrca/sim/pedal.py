"""The simulated foot pedal: presses made by the simulated worker, at chosen times."""

from __future__ import annotations

import bisect
from collections import deque

from hrca.devices import StepEvent, StepSignal
from hrca.sim.cell import SimCell
from hrca.validation import positive_float


class SimStepSignal(StepSignal):
    """Presses queued now (`press`) or at a simulated time (`press_at`).

    Parameters
    ----------
    cell : SimCell
        The cell whose physics steps bring the scheduled presses.
    """

    def __init__(self, cell: SimCell) -> None:
        self.cell = cell
        self._scheduled: list[float] = []
        self._events: deque[StepEvent] = deque()
        cell.on_step(self._on_step)

    def connect(self) -> None:
        """Nothing to open."""

    def close(self) -> None:
        """Forget presses not yet taken."""
        self._events.clear()
        self._scheduled.clear()

    def press(self) -> None:
        """Press the pedal now."""
        self._events.append(StepEvent(self.cell.time))

    def press_at(self, time: float) -> None:
        """Press the pedal when the simulated time reaches `time` [s]."""
        bisect.insort(self._scheduled, float(time))

    def _on_step(self) -> None:
        while self._scheduled and self._scheduled[0] <= self.cell.time + 1e-9:
            self._events.append(StepEvent(self._scheduled.pop(0)))

    def poll(self) -> StepEvent | None:
        """The oldest press not yet taken, or None."""
        return self._events.popleft() if self._events else None

    def wait(self, timeout: float) -> StepEvent | None:
        """Run the simulation for up to `timeout` [s] until a press; None if none came."""
        timeout = positive_float("timeout", timeout)
        end = self.cell.time + timeout
        while not self._events and self.cell.time < end - 1e-9:
            self.cell.step()
        return self.poll()
