"""The event stream of a session: what a teaching or an assembly session tells the world while
it runs. The CLI subscribes to print progress; an operator panel, recorders and viewers
subscribe the same way; in the twin the simulated worker listens to the steps.

Every event is a frozen dataclass with the session's `time` [s] (the cell clock: simulated
seconds in the twin, monotonic wall time on the real cell). Poses are in the robot base
frame, wrenches in the sensor frame, SI units.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

from numpy.typing import NDArray

from hrca.devices import RGBDFrame, RobotState, Wrench
from hrca.geometry import Pose
from hrca.vision.detections import HoleDetections

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Event:
    """What every event has.

    Parameters
    ----------
    time : float
        When it happened [s], on the cell clock.
    """

    time: float


@dataclass(frozen=True)
class StepChanged(Event):
    """A session entered a step.

    Parameters
    ----------
    session : str
        ``"teaching"`` or ``"assembly"``.
    step : str
        The step's name (e.g. ``"wait_for_bar"``, ``"insert"``, ``"done"``, ``"failed"``).
    prompt : str
        What the worker must do now, in a sentence.
    """

    session: str
    step: str
    prompt: str


@dataclass(frozen=True)
class CycleSample(Event):
    """One control cycle.

    Parameters
    ----------
    state : RobotState
        What the robot measured.
    command : Pose
        T_base_tool commanded this cycle.
    wrench : Wrench, optional
        The F/T reading of the cycle, where the session read one.
    """

    state: RobotState
    command: Pose
    wrench: Wrench | None = None


@dataclass(frozen=True)
class FrameCaptured(Event):
    """The camera delivered a frame and the detector looked at it.

    Parameters
    ----------
    frame : RGBDFrame
    detections : HoleDetections
        The holes found in it.
    target : int, optional
        The hole chosen, once chosen.
    """

    frame: RGBDFrame
    detections: HoleDetections
    target: int | None = None


@dataclass(frozen=True)
class PathPlanned(Event):
    """The insertion's movement, planned from the skill before it starts.

    Parameters
    ----------
    positions : ndarray, shape (N, 3)
        The planned tool positions, T_base_tool [m], one per control cycle (for a bar that
        is followed: as planned to where the hole was seen).
    T_base_hole : Pose
        The hole it was planned to.
    """

    positions: NDArray
    T_base_hole: Pose


@dataclass(frozen=True)
class Recorded(Event):
    """More of a demonstration is safely on disk (published in the first cycle after the
    recording's writer thread flushed one or more blocks).

    Parameters
    ----------
    path : str
        The file being written (its partial path until the recording is finished).
    samples : int
        Samples written and flushed so far.
    """

    path: str
    samples: int


@dataclass(frozen=True)
class SafetyStop(Event):
    """The robot stopped and holds.

    Parameters
    ----------
    reason : str
        Why (e.g. the KTC's stop, a force limit, a broken reading).
    """

    reason: str


@dataclass(frozen=True)
class Message(Event):
    """A line worth telling the worker or the integrator.

    Parameters
    ----------
    level : str
        ``"info"``, ``"warning"`` or ``"error"``.
    text : str
    """

    level: str
    text: str


@dataclass(frozen=True)
class SessionEnded(Event):
    """The session is over.

    Parameters
    ----------
    session : str
        ``"teaching"`` or ``"assembly"``.
    success : bool
        Whether it did what it was for.
    message : str
        How it ended, in a sentence.
    """

    session: str
    success: bool
    message: str


Subscriber = Callable[[Event], None]


class EventBus:
    """Hands every published event to each subscriber, in the order they subscribed.

    A subscriber that raises is logged and dropped from this event only: a viewer's bug
    never stops a robot mid-movement.
    """

    def __init__(self) -> None:
        self._subscribers: list[Subscriber] = []

    def subscribe(self, subscriber: Subscriber) -> Callable[[], None]:
        """Add `subscriber`; returns the call that removes it again."""
        self._subscribers.append(subscriber)
        return lambda: self._subscribers.remove(subscriber)

    def publish(self, event: Event) -> None:
        """Hand `event` to every subscriber."""
        for subscriber in list(self._subscribers):
            try:
                subscriber(event)
            except Exception:
                log.exception("an event subscriber failed on %s", type(event).__name__)
