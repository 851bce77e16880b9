"""Trimming an episode: its idle start and end cut, found from the tool's speed and the force
on it (`hrca.assembly.activity`), or given as times."""

from __future__ import annotations

from dataclasses import dataclass

from hrca.assembly.activity import find_activity
from hrca.episodes.dataset import Trim
from hrca.errors import InvalidInputError
from hrca.recording import Demonstration


@dataclass(frozen=True)
class TrimThresholds:
    """What counts as idle, and what is kept around the activity.

    The start and the end are found with different speeds: before the start no one touches
    the tool and a held robot is still, so the least motion is the person taking it; at the
    end the person still holds the tool, whose tremor (8–12 Hz, tens of µm) is no
    insertion, so the end is the last time the tool gets farther than `end_speed` ×
    `end_window` (0.1 mm) within the coming `end_window`.

    Parameters
    ----------
    start_speed : float
        Tool speed [m/s] (central differences) above which the activity has begun; above
        the still robot's noise (a real arm's encoders: raise it where they are noisier).
    end_speed : float
        Mean tool speed [m/s] over the coming `end_window` above which the activity goes on.
    end_window : float
        [s].
    force : float
        Force [N] on the tool (the compensated wrench: tared, gravity-compensated, past the
        KTC's deadband) above which someone or something pushes.
    min_active : float
        Shortest activity that counts [s]: a shorter knock or spike stays idle.
    margin : float
        Idle time kept before the start and after the end [s].
    """

    start_speed: float = 0.0001
    end_speed: float = 0.0005
    end_window: float = 0.2
    force: float = 0.5
    min_active: float = 0.02
    margin: float = 0.0

    def __post_init__(self) -> None:
        for name in ("start_speed", "end_speed", "force"):
            if not getattr(self, name) > 0:
                raise InvalidInputError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("end_window", "min_active", "margin"):
            if not getattr(self, name) >= 0:
                raise InvalidInputError(f"{name} must be ≥ 0 [s], got {getattr(self, name)!r}")

    def to_dict(self) -> dict[str, float]:
        return {
            "start_speed_mps": self.start_speed,
            "end_speed_mps": self.end_speed,
            "end_window_s": self.end_window,
            "force_n": self.force,
            "min_active_s": self.min_active,
            "margin_s": self.margin,
        }


def auto_trim(demo: Demonstration, thresholds: TrimThresholds | None = None) -> Trim:
    """The trim of `demo` that cuts its idle start and end (method ``"auto"``).

    Raises
    ------
    InvalidInputError
        If the demonstration has fewer than 3 samples or is never active.
    """
    t = thresholds or TrimThresholds()
    common = (demo.times, demo.positions, demo.wrench_control)
    start = find_activity(*common, t.start_speed, t.force, t.min_active).start
    end = find_activity(*common, t.end_speed, t.force, t.min_active, t.end_window).end
    if not end > start:
        raise InvalidInputError(
            f"the activity found ends ({end:.3f} s) before it starts ({start:.3f} s): "
            "trim by time instead"
        )
    first, last = float(demo.times[0]), float(demo.times[-1])
    return Trim(max(first, start - t.margin), min(last, end + t.margin), "auto", t.to_dict())


def time_trim(demo: Demonstration, start: float | None, end: float | None) -> Trim:
    """The trim of `demo` from `start` to `end` [s after its first sample] (None: its own
    start or end; method ``"time"``).

    Raises
    ------
    InvalidInputError
        If the span is empty or outside the recording.
    """
    first, last = float(demo.times[0]), float(demo.times[-1])
    begin = first if start is None else first + start
    finish = last if end is None else first + end
    if not first <= begin < finish <= last + 1e-9:
        raise InvalidInputError(
            f"the trim {begin - first:.3f}–{finish - first:.3f} s must lie within the "
            f"recording, 0–{last - first:.3f} s, and end after it starts"
        )
    return Trim(begin, min(finish, last), "time")
