"""The wrist force/torque sensor and its timestamped reading."""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.devices.device import Device
from hrca.geometry import Pose


@dataclass(frozen=True)
class Wrench:
    """A timestamped force/torque reading: time [s], force (3,) [N], torque (3,) [N·m], in
    the sensor frame; saturated flags a reading at the sensor's range."""

    time: float
    force: NDArray
    torque: NDArray
    saturated: bool = False

    def as_array(self) -> NDArray:
        """(6,) [fx, fy, fz, tx, ty, tz]."""
        return np.concatenate((self.force, self.torque))

    @property
    def broken(self) -> bool:
        """Whether the reading cannot be trusted: not finite, or at the sensor's range."""
        return self.saturated or not bool(np.all(np.isfinite(self.as_array())))


#: The oldest reading a movement under force control may act on [s] (25 samples at 500 Hz).
MAX_WRENCH_AGE = 0.05


def stale(wrench: Wrench, now: float, max_age: float = MAX_WRENCH_AGE) -> str | None:
    """Why `wrench` is too old to act on at `now` [s] (the robot's time, on the cell clock),
    or None: a stream that stopped delivering, or one that repeats an old sample."""
    age = now - wrench.time
    if age > max_age:
        return f"the F/T reading is stale: {1e3 * age:.0f} ms old (at most {1e3 * max_age:g} ms)"
    return None


class ForceTorqueSensor(Device):
    """A wrist force/torque sensor."""

    @property
    @abstractmethod
    def rate(self) -> float:
        """Sample rate [Hz]."""

    @property
    @abstractmethod
    def T_tool_sensor(self) -> Pose:
        """Pose of the sensor frame in the tool frame."""

    @abstractmethod
    def read(self) -> Wrench:
        """The latest sample (biased by the last `tare`)."""

    @abstractmethod
    def tare(self, n_samples: int = 50) -> Wrench:
        """Average `n_samples` readings and subtract that bias from later readings; returns
        the bias."""
