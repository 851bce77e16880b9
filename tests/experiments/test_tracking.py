"""Hole detection on a frame of the twin, and tracking while the bar is carried."""

import numpy as np
import pytest

from hrca.errors import InvalidInputError
from hrca.experiments.tracking import TrackingResult, detect_frame, track_handover
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.carry import hole_poses_now
from hrca.sim.cell import SimCell
from hrca.vision.overlay import draw_detections
from hrca.vision.pipeline import ClassicalHoleDetector
from hrca.vision.tracking import HoleTracker, TrackerSettings


def test_a_frame_gives_the_three_holes_within_a_millimetre():
    cell = SimCell.from_seed(21)
    with SimRGBDCamera(cell, np.random.default_rng(21)) as camera:
        shot = detect_frame(cell, camera, ClassicalHoleDetector())
    assert sorted(shot.errors) == [0, 1, 2]
    assert max(shot.errors.values()) < 0.001
    overlay = draw_detections(shot.frame, shot.detections)
    assert overlay.shape == shot.frame.color.shape
    assert np.any(overlay != shot.frame.color)  # the rims are drawn


def test_the_holes_are_tracked_while_the_bar_is_carried():
    cell = SimCell.from_seed(22)
    start = cell.scene.hole_poses()[1].position.copy()
    detect = ClassicalHoleDetector()
    seen = []  # where the middle hole truly was at each frame

    def detector(frame):
        seen.append(np.linalg.norm(hole_poses_now(cell)[1].position - start))
        return detect(frame)

    with SimRGBDCamera(cell, np.random.default_rng(22)) as camera:
        result = track_handover(cell, camera, detector, duration=1.0)
    assert result.frames >= 2
    assert result.median_error < 0.001
    assert result.all_found > 0.9
    assert max(seen) > 0.005  # the bar really was carried (out and back)


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan"), float("inf"), 601.0, "5"])
def test_a_duration_that_is_not_finite_positive_and_bounded_is_refused(duration):
    with pytest.raises(InvalidInputError) as error:
        track_handover(SimCell.from_seed(0), None, None, duration)  # refused before any frame
    assert str(error.value) == (
        f"duration [s] must be a finite number in (0, 600], got {duration!r}"
    )


def test_the_shortest_duration_still_scores_one_frame():
    cell = SimCell.from_seed(22)
    with SimRGBDCamera(cell, np.random.default_rng(22)) as camera:
        result = track_handover(cell, camera, ClassicalHoleDetector(), duration=1e-9)
    assert result.frames == 1
    assert result.last.detections is not None


def test_the_hand_over_is_tracked_between_detections_and_compared_with_fresh_ones():
    cell = SimCell.from_seed(22)
    tracker = HoleTracker(ClassicalHoleDetector(), settings=TrackerSettings(redetect_every=3))
    with SimRGBDCamera(cell, np.random.default_rng(22)) as camera:
        result = track_handover(cell, camera, None, 1.0, tracker, compare=True)
    run = result.tracking
    assert run is not None
    assert run.keyframes >= 1
    assert run.tracked >= 1
    assert run.keyframes + run.tracked <= result.frames
    assert run.vs_fresh_median < 0.5e-3
    assert run.vs_truth_max < 1e-3
    assert run.update_ms_median > 0.0
    assert result.all_found > 0.9
    assert TrackingResult.__dataclass_fields__["tracking"].default is None


def test_hrca_detect_live_track_prints_the_tracker_and_refuses_track_alone(tmp_path):
    from typer.testing import CliRunner

    from hrca.cli import app

    runner = CliRunner()
    command = ["detect", "--seed", "22", "--detector", "classical", "--out", str(tmp_path)]
    result = runner.invoke(app, [*command, "--live", "--track", "--every", "3", "--duration", "1"])
    assert result.exit_code == 0, result.output
    assert "tracked frames" in result.output
    assert "against a fresh detection" in result.output
    refused = runner.invoke(app, [*command, "--track"])
    assert refused.exit_code != 0
    assert "only with --live" in refused.output
