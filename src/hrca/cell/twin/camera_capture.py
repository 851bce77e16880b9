"""The twin's camera during a session, recorded beside its demonstration: a colour and depth
frame every `period` of the twin's clock, to a camera recording
(`hrca.episodes.camera_recording`)."""

from __future__ import annotations

import logging
from pathlib import Path

from hrca.cell.events import CycleSample, Event, EventBus, SessionEnded
from hrca.episodes.camera_recording import CameraRecordingWriter
from hrca.errors import HrcaError
from hrca.randomness import Stream, stream
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.validation import positive_float

log = logging.getLogger(__name__)


class TwinCameraCapture:
    """Frames of the twin's camera, taken as a session's cycles pass, into a camera recording.

    Use `attach` as a twin session's `scenario` hook (`teach_in_twin`); the recording closes
    when the session ends (or with `close`). A frame costs ~30 ms of rendering; a failure to
    capture or write stops the capture (logged), never the session.

    Parameters
    ----------
    path : Path
        The camera recording to write.
    period : float
        Time between frames [s, the twin's clock].
    seed : int
        Of the camera's noise stream (the scene's seed, as the twin's sessions use).
    """

    def __init__(self, path: Path, period: float = 0.1, seed: int = 0) -> None:
        self.path = Path(path)
        self.period = positive_float("period", period)
        self.seed = seed
        self.frames = 0
        self._camera: SimRGBDCamera | None = None
        self._writer: CameraRecordingWriter | None = None
        self._next = -float("inf")
        self._unsubscribe = None

    def attach(self, cell: SimCell, events: EventBus) -> None:
        """Start with `cell`'s camera and follow the session on `events` (the `scenario`
        signature)."""
        self._camera = SimRGBDCamera(cell, stream(self.seed, Stream.CAMERA_NOISE))
        self._unsubscribe = events.subscribe(self)

    def __call__(self, event: Event) -> None:
        if isinstance(event, SessionEnded):
            self.close()
        elif isinstance(event, CycleSample) and event.time >= self._next and self._camera:
            self._next = event.time + self.period
            try:
                self._take(event.time)
            except (HrcaError, OSError, RuntimeError) as error:
                log.warning("the camera capture stopped: %s", error)
                self.close()

    def _take(self, time: float) -> None:
        assert self._camera is not None
        frame = self._camera.capture()
        if self._writer is None:
            assert frame.T_base_camera is not None
            self._writer = CameraRecordingWriter(
                self.path, frame.intrinsics, frame.T_base_camera, overwrite=True
            )
        self._writer.add(time, frame.color, frame.depth)
        self.frames += 1

    def close(self) -> None:
        """Finish the recording and release the renderer (idempotent)."""
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._camera is not None:
            self._camera.close()
            self._camera = None
