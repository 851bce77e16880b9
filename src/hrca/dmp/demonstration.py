"""Preparing one demonstration for a DMP fit: time base, optional low-pass, derivatives."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import butter, sosfiltfilt

from hrca.errors import InvalidInputError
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


def lowpass(values: NDArray, dt: float, cutoff_hz: float) -> NDArray:
    """Zero-phase 4th-order Butterworth low-pass of samples (T, n) taken every dt [s]."""
    nyquist = 0.5 / dt
    if cutoff_hz >= nyquist:
        raise InvalidInputError(
            f"cutoff_hz must be below the Nyquist frequency {nyquist:.4g} Hz, got {cutoff_hz}"
        )
    sos = butter(4, cutoff_hz, fs=1.0 / dt, output="sos")
    pad = min(values.shape[0] - 1, 3 * (2 * sos.shape[0] + 1) * 4)
    return sosfiltfilt(sos, values, axis=0, padlen=pad)


def derivatives(values: NDArray, times: NDArray) -> tuple[NDArray, NDArray]:
    """First and second time derivatives (T, n) of samples (T, n), second-order accurate."""
    first = np.gradient(values, times, axis=0, edge_order=2)
    return first, np.gradient(first, times, axis=0, edge_order=2)
