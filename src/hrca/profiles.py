"""Time-scaling profiles s(u) on u ∈ [0, 1], rising from 0 to 1 at rest: how hrca's scripted
motions (straight-line moves, the simulated people's intended paths, the writing hand) get
from their start to their end."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def smoothstep(u: ArrayLike) -> NDArray:
    """7th-order smoothstep s(u) (...,): zero velocity, acceleration and jerk at both ends."""
    u = np.asarray(u, dtype=np.float64)
    return u**4 * (35.0 - 84.0 * u + 70.0 * u**2 - 20.0 * u**3)


def minimum_jerk(u: float) -> tuple[float, float]:
    """5th-order minimum-jerk s(u) and ds/du at u (clipped to [0, 1]).

    The profile of a human reach (Flash and Hogan): zero velocity and acceleration at both
    ends.
    """
    u = min(max(u, 0.0), 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2), 30.0 * u**2 * (1.0 - u) ** 2
