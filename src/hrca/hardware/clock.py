"""The real-time clock of the real cell."""

from __future__ import annotations

import time

from hrca.devices import Clock


class WallClock(Clock):
    """Monotonic wall time [s]."""

    def now(self) -> float:
        """Seconds on the monotonic clock."""
        return time.monotonic()

    def sleep(self, duration: float) -> None:
        """Sleep `duration` [s] (nothing for duration ≤ 0)."""
        if duration > 0.0:
            time.sleep(duration)
