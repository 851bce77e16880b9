"""A smooth synthetic 6-DoF demonstration, for examples, tests and benchmarks.

The tool moves from a start pose to a goal pose along a curved path and turns on the way,
starting and ending at rest (velocity, acceleration and jerk zero at both ends), like a
reach-and-insert motion taught by hand.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrca.geometry import quat_exp, quat_multiply
from hrca.profiles import smoothstep


class SyntheticDemonstration(NamedTuple):
    """times (T,) [s]; positions (T, 3) [m]; quaternions (T, 4) (w, x, y, z), continuous."""

    times: NDArray
    positions: NDArray
    quaternions: NDArray


def synthetic_demonstration(
    rng: np.random.Generator, duration: float = 4.0, n_samples: int = 2000
) -> SyntheticDemonstration:
    """A random smooth reach-and-turn of `duration` [s] sampled at `n_samples` points.

    The position travels 15–30 cm with a sideways bow of up to 5 cm; the orientation turns
    20–50° about a random axis with a wobble of up to 10° on the way.
    """
    times = np.linspace(0.0, duration, n_samples)
    sigma = smoothstep(times / duration)[:, None]
    bump = np.sin(np.pi * sigma) ** 2
    start = np.array([0.45, -0.1, 0.35]) + rng.uniform(-0.05, 0.05, 3)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    bow = rng.normal(size=3)
    bow -= bow.dot(direction) * direction
    bow /= np.linalg.norm(bow)
    travel = rng.uniform(0.15, 0.30) * direction
    positions = start + sigma * travel + bump * rng.uniform(0.01, 0.05) * bow
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    turn = np.radians(rng.uniform(20.0, 50.0)) * axis
    wobble = np.radians(rng.uniform(2.0, 10.0)) * rng.normal(size=3) / np.sqrt(3.0)
    rotation_vectors = sigma * turn + bump * wobble
    q_start = quat_exp(rng.normal(size=3) * 0.5)
    quaternions = quat_multiply(quat_exp(0.5 * rotation_vectors), q_start)
    return SyntheticDemonstration(times, positions, quaternions)
