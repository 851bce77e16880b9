"""Hole detection on a single frame, and tracked while the worker moves the bar (the paper's
hand-over figure), in the twin: frames are rendered, detected and scored against the ground
truth as fast as the detector runs."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.devices import RGBDFrame
from hrca.geometry import Pose, quat_exp, quat_multiply
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.carry import hole_poses_now, move_bar
from hrca.sim.cell import SimCell
from hrca.validation import float_in
from hrca.vision.detections import HoleDetections
from hrca.vision.pipeline import Detector

#: Longest hand-over that `track_handover` runs [s].
MAX_DURATION = 600.0


@dataclass(frozen=True)
class DetectedFrame:
    """One frame, what was found in it and how well.

    Parameters
    ----------
    frame : RGBDFrame
        The frame.
    detections : HoleDetections
        What was found.
    truth : list of Pose
        The true T_base_hole of each hole.
    errors : dict of int to float
        The centre error of each found hole, by index [m].
    latency : float
        How long detection took [s].
    """

    frame: RGBDFrame
    detections: HoleDetections
    truth: list[Pose]
    errors: dict[int, float]
    latency: float


def detect_frame(cell: SimCell, camera: SimRGBDCamera, detector: Detector) -> DetectedFrame:
    """Capture a frame of `cell`, find its holes, score them."""
    frame = camera.capture()
    start = time.perf_counter()
    detections = detector(frame)
    latency = time.perf_counter() - start
    truth = hole_poses_now(cell)
    errors = {
        i: float(np.linalg.norm(h.T_base_hole.position - truth[i].position))
        for i, h in detections.by_index().items()
        if h.T_base_hole is not None and i < len(truth)
    }
    return DetectedFrame(frame, detections, truth, errors, latency)


@dataclass(frozen=True)
class TrackingResult:
    """The hand-over, tracked.

    Parameters
    ----------
    frames : int
        Frames processed.
    wall : float
        Wall time [s].
    rate : float
        Frame rate [Hz].
    times : numpy.ndarray, (frames,)
        Time of each frame since the carry began [s].
    median_error, worst_error : float
        Median and worst centre errors of the holes found [m] (NaN if none was).
    all_found : float
        Share of frames in which all holes were found.
    last : DetectedFrame
        The last frame.
    """

    frames: int
    wall: float
    rate: float
    times: NDArray
    median_error: float
    worst_error: float
    all_found: float
    last: DetectedFrame


def track_handover(
    cell: SimCell, camera: SimRGBDCamera, detector: Detector, duration: float = 3.0
) -> TrackingResult:
    """The worker carries the bar 6 cm sideways and back, turning it by up to 10°.

    Over `duration` [s] of wall time; every frame the detector can take is scored (one at
    least).

    Raises
    ------
    InvalidInputError
        If `duration` is not a finite number in (0, MAX_DURATION].
    """
    duration = float_in("duration [s]", duration, 0.0, MAX_DURATION, low_open=True)
    start_pose = cell.scene.T_base_fixture()
    errors, times, complete = [], [], []
    start = time.perf_counter()
    while True:
        elapsed = time.perf_counter() - start
        phase = np.sin(np.pi * min(elapsed / duration, 1.0))  # out and back
        turn = quat_exp([0.0, 0.0, 0.5 * np.radians(10.0 * phase)])
        shift = np.array([0.0, -0.06 * phase, 0.0])
        move_bar(
            cell,
            Pose(start_pose.position + shift, quat_multiply(turn, start_pose.quaternion)),
        )
        last = detect_frame(cell, camera, detector)
        errors.extend(last.errors.values())
        complete.append(len(last.errors) == len(last.truth))
        times.append(elapsed)
        if time.perf_counter() - start >= duration:
            break
    wall = time.perf_counter() - start
    found = np.array(errors) if errors else np.array([np.nan])
    return TrackingResult(
        len(times),
        wall,
        len(times) / wall,
        np.array(times),
        float(np.median(found)),
        float(np.max(found)),
        float(np.mean(complete)),
        last,
    )
