"""When a demonstration is active: its idle start and end found by thresholds on the tool's
speed and on the force of the hand on it.

A sample is *active* when the tool moves faster than `speed_threshold` [m/s] (the speed by
central differences of the measured positions, or, with a `lookahead` [s], the mean speed
over the coming `lookahead`: how far the tool gets from where it is, which a tremor of tens
of µm does not move past the threshold) or, where a wrench is given, when the force
on the tool exceeds `force_threshold` [N] (the compensated wrench: tared, gravity-compensated,
so a person's push and contact, not the tool's weight). Runs of active samples shorter than
`min_active` [s] (a knock, a spike) do not count. The activity runs from the first active
sample to the last.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.errors import InvalidInputError
from hrca.validation import finite_array

#: Tool speed [m/s] above which the tool counts as moving.
SPEED_THRESHOLD = 0.002
#: Force [N] on the tool (compensated) above which someone or something acts on it.
FORCE_THRESHOLD = 1.0


@dataclass(frozen=True)
class Activity:
    """The active span of a recording.

    Parameters
    ----------
    first, last : int
        Indices of the first and the last active sample.
    start, end : float
        Their times [s].
    """

    first: int
    last: int
    start: float
    end: float


def tool_speed(times: NDArray, positions: NDArray, lookahead: float = 0.0) -> NDArray:
    """The tool's speed (N,) [m/s] from times (N,) [s] and positions (N, 3) [m]: by central
    differences (`lookahead` 0), or the distance to where the tool is `lookahead` [s] later
    over that time (up to the last sample; 0 at the last)."""
    if lookahead <= 0.0:
        return np.linalg.norm(np.gradient(positions, times, axis=0), axis=1)
    later = np.searchsorted(times, times + lookahead, side="right") - 1
    span = times[later] - times
    distance = np.linalg.norm(positions[later] - positions, axis=1)
    return np.divide(distance, span, out=np.zeros_like(span), where=span > 0)


def find_activity(
    times: ArrayLike,
    positions: ArrayLike,
    wrench: ArrayLike | None = None,
    speed_threshold: float = SPEED_THRESHOLD,
    force_threshold: float = FORCE_THRESHOLD,
    min_active: float = 0.0,
    lookahead: float = 0.0,
) -> Activity:
    """The active span of a recording (see the module's docstring).

    Parameters
    ----------
    times : array_like, (N,)
        Increasing sample times [s], N ≥ 3.
    positions : array_like, (N, 3)
        Tool positions [m].
    wrench : array_like, (N, 6), optional
        The compensated wrench [N, N·m]; only its force counts. None: the speed alone.
    speed_threshold, force_threshold : float
        [m/s] and [N], > 0.
    min_active : float
        Shortest run of active samples that counts [s], ≥ 0.
    lookahead : float
        Take the speed over the coming `lookahead` [s] (`tool_speed`), ≥ 0.

    Raises
    ------
    InvalidInputError
        On bad shapes or thresholds, fewer than 3 samples, or no activity at all.
    """
    times = finite_array("times", times, (None,))
    if times.size < 3:
        raise InvalidInputError(f"the recording has only {times.size} samples")
    if not np.all(np.diff(times) > 0):
        raise InvalidInputError("times must increase")
    positions = finite_array("positions", positions, (times.size, 3))
    for name, value in (("speed_threshold", speed_threshold), ("force_threshold", force_threshold)):
        if not value > 0:
            raise InvalidInputError(f"{name} must be > 0, got {value!r}")
    for name, value in (("min_active", min_active), ("lookahead", lookahead)):
        if not value >= 0:
            raise InvalidInputError(f"{name} must be ≥ 0 [s], got {value!r}")
    active = tool_speed(times, positions, lookahead) > speed_threshold
    if wrench is not None:
        forces = finite_array("wrench", wrench, (times.size, 6))[:, :3]
        active |= np.linalg.norm(forces, axis=1) > force_threshold
    if min_active > 0:
        active = _without_short_runs(times, active, min_active)
    found = np.flatnonzero(active)
    if found.size == 0:
        what = "moves" if wrench is None else "moves or is pushed"
        raise InvalidInputError(
            f"the tool never {what} in the recording (speed ≤ {speed_threshold} m/s"
            + ("" if wrench is None else f", force ≤ {force_threshold} N")
            + ")"
        )
    first, last = int(found[0]), int(found[-1])
    return Activity(first, last, float(times[first]), float(times[last]))


def _without_short_runs(times: NDArray, active: NDArray, min_active: float) -> NDArray:
    """`active` (N,) bool with its runs shorter than `min_active` [s] cleared."""
    kept = active.copy()
    edges = np.flatnonzero(np.diff(np.concatenate(([0], active.astype(np.int8), [0]))))
    for begin, end in zip(edges[::2], edges[1::2], strict=True):  # runs [begin, end)
        if times[end - 1] - times[begin] < min_active:
            kept[begin:end] = False
    return kept
