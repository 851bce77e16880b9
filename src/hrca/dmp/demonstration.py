"""Preparing one demonstration for a DMP fit: its time base and its resampling."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.errors import InvalidInputError
from hrca.geometry import quat_slerp
from hrca.validation import increasing_times


class DemoTiming(NamedTuple):
    """Time base of a demonstration.

    times: (T,) [s] from 0; tau: duration [s]; dt: mean sample step [s].
    """

    times: NDArray
    tau: float
    dt: float


def demo_timing(times: ArrayLike, n_basis: int) -> DemoTiming:
    """Check the time stamps (T,) [s] of a demonstration and shift them to start at 0.

    Raises
    ------
    InvalidInputError
        If the times are not finite and strictly increasing, or there are fewer samples than
        basis functions (the forcing term would be under-determined).
    """
    times = increasing_times("times", times, min_samples=3)
    if times.size < n_basis:
        raise InvalidInputError(
            f"the demonstration has {times.size} samples, fewer than the {n_basis} basis "
            "functions; record more samples or use fewer basis functions"
        )
    times = times - times[0]
    return DemoTiming(times, float(times[-1]), float(times[-1] / (times.size - 1)))


def _brackets(times: NDArray, at: NDArray) -> tuple[NDArray, NDArray]:
    """Index i (M,) of the sample interval holding each time in `at`, clamped to the ends,
    and the fraction (M,) in [0, 1] of the way from times[i] to times[i + 1]."""
    clamped = np.clip(at, times[0], times[-1])
    index = np.clip(np.searchsorted(times, clamped, side="right") - 1, 0, times.size - 2)
    fraction = (clamped - times[index]) / (times[index + 1] - times[index])
    return index, fraction


def resample(times: NDArray, values: NDArray, at: NDArray) -> NDArray:
    """Values (T, n) at times (T,) linearly interpolated at `at` (M,), held past the ends."""
    index, fraction = _brackets(times, at)
    return values[index] + fraction[:, None] * (values[index + 1] - values[index])


def resample_quaternions(times: NDArray, quaternions: NDArray, at: NDArray) -> NDArray:
    """Unit quaternions (T, 4) at times (T,) slerped at `at` (M,), held past the ends."""
    index, fraction = _brackets(times, at)
    return quat_slerp(quaternions[index], quaternions[index + 1], fraction)
