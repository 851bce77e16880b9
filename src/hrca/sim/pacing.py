"""The twin in real time: a listener on the physics steps that sleeps whenever the simulated
time runs ahead of the wall clock, so that a person watching (an operator panel) sees the
cell move at its own speed."""

from __future__ import annotations

import time

from hrca.sim.cell import SimCell
from hrca.validation import positive_float


class RealTimePacer:
    """Keeps `cell`'s simulated time no more than `slack` [s] ahead of the wall clock × `rate`
    (the twin runs slower than that only where the computer cannot keep up).

    Parameters
    ----------
    cell : SimCell
        Paced from now on (the listener stays for the cell's life).
    rate : float
        Simulated seconds per wall second (1: real time).
    slack : float
        How far ahead it may run before sleeping [s].
    """

    def __init__(self, cell: SimCell, rate: float = 1.0, slack: float = 0.005) -> None:
        self.cell = cell
        self.rate = positive_float("rate", rate)
        self.slack = positive_float("slack", slack)
        self.restart()
        cell.on_step(self._on_step)

    def restart(self) -> None:
        """Pace from the present on (after a pause in which nothing stepped the cell)."""
        self._wall, self._sim = time.monotonic(), self.cell.time

    def _on_step(self) -> None:
        ahead = (self.cell.time - self._sim) / self.rate - (time.monotonic() - self._wall)
        if ahead > self.slack:
            time.sleep(ahead)
