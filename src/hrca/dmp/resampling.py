"""Resampling a demonstration onto another time grid."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hrca.geometry import quat_slerp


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
