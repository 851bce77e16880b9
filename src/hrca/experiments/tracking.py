"""Hole detection on a single frame, and tracked while the worker moves the bar (the paper's
hand-over figure), in the twin: frames are rendered, detected (or, with a
`hrca.vision.tracking.HoleTracker`, detected every few frames and tracked in between) and
scored against the ground truth as fast as the detector runs."""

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
from hrca.vision.tracking import HoleTracker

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
    return _scored(cell, frame, detections, time.perf_counter() - start)


def _scored(
    cell: SimCell, frame: RGBDFrame, detections: HoleDetections, latency: float
) -> DetectedFrame:
    """`detections` of `frame` scored against the twin's holes now."""
    truth = hole_poses_now(cell)
    errors = {
        i: float(np.linalg.norm(h.T_base_hole.position - truth[i].position))
        for i, h in detections.by_index().items()
        if h.T_base_hole is not None and i < len(truth)
    }
    return DetectedFrame(frame, detections, truth, errors, latency)


@dataclass(frozen=True)
class TrackedRun:
    """How the tracker did over a hand-over (`track_handover` with a tracker).

    Parameters
    ----------
    keyframes, tracked, lost : int
        Frames detected afresh, frames tracked, and frames in which the track was lost.
    update_ms_median, update_ms_p95 : float
        Latency of a tracked frame's update [ms] (NaN without one).
    detect_ms_median : float
        Latency of a keyframe's detection [ms].
    update_rate : float
        Tracked updates per second of processing, 1000 / update_ms_median [Hz].
    processing_rate : float
        Frames per second of processing, detections included (rendering excluded) [Hz].
    vs_fresh_median, vs_fresh_max : float
        Centre distance of each tracked hole from a fresh detection of the same frame [m]
        (NaN where not compared or none matched).
    vs_truth_median, vs_truth_max : float
        Centre error of each tracked hole against the twin [m] (tracked frames only).
    """

    keyframes: int
    tracked: int
    lost: int
    update_ms_median: float
    update_ms_p95: float
    detect_ms_median: float
    update_rate: float
    processing_rate: float
    vs_fresh_median: float
    vs_fresh_max: float
    vs_truth_median: float
    vs_truth_max: float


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
    tracking : TrackedRun or None
        How the tracker did (None: every frame detected).
    """

    frames: int
    wall: float
    rate: float
    times: NDArray
    median_error: float
    worst_error: float
    all_found: float
    last: DetectedFrame
    tracking: TrackedRun | None = None


def track_handover(
    cell: SimCell,
    camera: SimRGBDCamera,
    detector: Detector,
    duration: float = 3.0,
    tracker: HoleTracker | None = None,
    compare: bool = False,
) -> TrackingResult:
    """The worker carries the bar 6 cm sideways and back, turning it by up to 10°.

    Over `duration` [s] of wall time; every frame the detector can take is scored (one at
    least). With a `tracker`, each frame goes to it instead (it detects every few frames
    with its own detector and tracks in between) and the result's ``tracking`` says how it
    did; with `compare`, each tracked frame is also detected afresh with the tracker's
    detector, untimed, the carry's clock paused meanwhile, and the tracked holes are
    compared with those.

    Raises
    ------
    InvalidInputError
        If `duration` is not a finite number in (0, MAX_DURATION].
    """
    duration = float_in("duration [s]", duration, 0.0, MAX_DURATION, low_open=True)
    start_pose = cell.scene.T_base_fixture()
    errors, times, complete = [], [], []
    updates, detections_ms, truth_errors, fresh_errors = [], [], [], []
    lost, busy = 0, 0.0  # frames lost; time spent by the tracker [s]
    paused = 0.0  # time spent on comparisons, off the carry's clock [s]
    start = time.perf_counter()
    while True:
        elapsed = time.perf_counter() - start - paused
        phase = np.sin(np.pi * min(elapsed / duration, 1.0))  # out and back
        turn = quat_exp([0.0, 0.0, 0.5 * np.radians(10.0 * phase)])
        shift = np.array([0.0, -0.06 * phase, 0.0])
        move_bar(
            cell,
            Pose(start_pose.position + shift, quat_multiply(turn, start_pose.quaternion)),
        )
        if tracker is None:
            last = detect_frame(cell, camera, detector)
        else:
            frame = camera.capture()
            began = time.perf_counter()
            update = tracker(frame)
            last = _scored(cell, frame, update.detections, time.perf_counter() - began)
            lost += update.lost
            busy += last.latency
            if update.detected:
                detections_ms.append(1000.0 * last.latency)
            elif not update.lost:
                updates.append(1000.0 * last.latency)
                truth_errors.extend(last.errors.values())
                if compare:
                    began = time.perf_counter()
                    fresh_errors.extend(_distances(update.detections, tracker.detector(frame)))
                    paused += time.perf_counter() - began
        errors.extend(last.errors.values())
        complete.append(len(last.errors) == len(last.truth))
        times.append(elapsed)
        if time.perf_counter() - start - paused >= duration:
            break
    wall = time.perf_counter() - start
    found = np.array(errors) if errors else np.array([np.nan])
    tracking = None
    if tracker is not None:
        tracking = _tracked_run(
            updates, detections_ms, lost, len(times), busy, truth_errors, fresh_errors
        )
    return TrackingResult(
        len(times),
        wall,
        len(times) / wall,
        np.array(times),
        float(np.median(found)),
        float(np.max(found)),
        float(np.mean(complete)),
        last,
        tracking,
    )


def _distances(tracked: HoleDetections, fresh: HoleDetections) -> list[float]:
    """Centre distances [m] between the holes of the same index with base poses."""
    other = fresh.by_index()
    return [
        float(np.linalg.norm(h.T_base_hole.position - other[i].T_base_hole.position))
        for i, h in tracked.by_index().items()
        if i in other and h.T_base_hole is not None and other[i].T_base_hole is not None
    ]


def _tracked_run(
    updates: list[float],
    detections_ms: list[float],
    lost: int,
    frames: int,
    busy: float,
    truth_errors: list[float],
    fresh_errors: list[float],
) -> TrackedRun:
    def stats(values: list[float]) -> tuple[float, float]:
        return (float(np.median(values)), float(np.max(values))) if values else (np.nan, np.nan)

    update_ms = float(np.median(updates)) if updates else float("nan")
    return TrackedRun(
        keyframes=len(detections_ms),
        tracked=len(updates),
        lost=lost,
        update_ms_median=update_ms,
        update_ms_p95=float(np.percentile(updates, 95)) if updates else float("nan"),
        detect_ms_median=float(np.median(detections_ms)) if detections_ms else float("nan"),
        update_rate=1000.0 / update_ms if updates else float("nan"),
        processing_rate=frames / busy if busy > 0.0 else float("nan"),
        vs_fresh_median=stats(fresh_errors)[0],
        vs_fresh_max=stats(fresh_errors)[1],
        vs_truth_median=stats(truth_errors)[0],
        vs_truth_max=stats(truth_errors)[1],
    )
