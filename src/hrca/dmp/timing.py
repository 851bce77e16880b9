"""Time bases: of a demonstration, and of a rollout (its output grid and integration grid)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.errors import InvalidInputError
from hrca.validation import increasing_times, positive_float

#: Most samples a rollout may ask for.
MAX_SAMPLES = 10_000_000
#: Shortest median sample step [s] of a demonstration: 1 µs (1 MHz). Faster is no recording
#: of a movement but times in the wrong unit, and the integrator's gains (∝ 1/τ²) overflow.
MIN_STEP = 1e-6


class DemoTiming(NamedTuple):
    """Time base of a demonstration.

    times: (T,) [s] from 0; tau: duration [s]; dt: median sample step [s].
    """

    times: NDArray
    tau: float
    dt: float


def demo_timing(times: ArrayLike, n_basis: int) -> DemoTiming:
    """Check the time stamps (T,) [s] of a demonstration and shift them to start at 0.

    Raises
    ------
    InvalidInputError
        If the times are not finite and strictly increasing, their median step is below
        `MIN_STEP`, or there are fewer samples than basis functions (the forcing term would be
        under-determined).
    """
    times = increasing_times("times", times, min_samples=3)
    if times.size < n_basis:
        raise InvalidInputError(
            f"the demonstration has {times.size} samples, fewer than the {n_basis} basis "
            "functions; record more samples or use fewer basis functions"
        )
    times = times - times[0]
    step = float(np.median(np.diff(times)))
    if step < MIN_STEP:
        raise InvalidInputError(
            f"times: the median sample step is {step:.3g} s, below {MIN_STEP:g} s; times must "
            "be in seconds"
        )
    return DemoTiming(times, float(times[-1]), step)


def rollout_times(duration: float, dt: float, until: float | None) -> NDArray:
    """Output times (N,) [s] of a rollout: steps of dt from 0, the last one ending at `until`.

    `until` defaults to `duration` and must not be shorter; the last step is shortened so the
    rollout ends exactly at `until`.
    """
    duration = positive_float("duration", duration)
    dt = positive_float("dt", dt)
    end = duration if until is None else positive_float("until", until)
    if end < duration * (1.0 - 1e-12):
        raise InvalidInputError(f"until must be ≥ duration ({duration} s), got {end} s")
    if dt > duration:
        raise InvalidInputError(f"dt must not exceed the duration ({duration} s), got {dt} s")
    n_steps = int(np.ceil(end / dt - 1e-9))
    if n_steps > MAX_SAMPLES:
        raise InvalidInputError(f"until / dt asks for {n_steps} samples; at most {MAX_SAMPLES}")
    times = np.arange(n_steps + 1) * dt
    times[-1] = end
    return times


class RolloutClock(NamedTuple):
    """Time base of a rollout.

    tau: its duration [s]; times: output samples (N,) [s]; fine: integration samples
    ((N − 1) · stride + 1,) [s], each output step split in `stride` equal parts, so that
    ``fine[::stride] == times``.
    """

    tau: float
    times: NDArray
    fine: NDArray
    stride: int


def rollout_clock(
    tau: float, dt: float, duration: float | None, step: float | None, until: float | None
) -> RolloutClock:
    """The clock of a rollout of a DMP demonstrated over tau [s] and sampled every dt [s].

    duration, step and until are the caller's choices (None: tau, dt and the duration).
    Integration never takes steps longer than the demonstration's, scaled in time with the
    movement: the forcing term is followed as finely as it was fitted, whatever the output
    step.
    """
    duration = tau if duration is None else positive_float("duration", duration)
    times = rollout_times(duration, dt if step is None else step, until)
    longest = dt * duration / tau
    stride = max(1, int(np.ceil(np.max(np.diff(times)) / longest - 1e-9)))
    if (times.size - 1) * stride + 1 > MAX_SAMPLES:
        raise InvalidInputError(
            f"the rollout needs {(times.size - 1) * stride + 1} integration samples; "
            f"at most {MAX_SAMPLES}"
        )
    parts = np.arange(stride) / stride
    fine = np.append((times[:-1, None] + np.diff(times)[:, None] * parts).ravel(), times[-1])
    return RolloutClock(duration, times, fine, stride)
