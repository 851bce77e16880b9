"""The hole tracker: it follows a bar moved by a known rigid motion between two rendered
frames, reports the track lost when the bar leaves the view, and detects afresh when it
must."""

import numpy as np
import pytest

from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_exp, quat_multiply
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.carry import hole_poses_now, move_bar
from hrca.sim.cell import SimCell
from hrca.vision.detections import BarPrior
from hrca.vision.pipeline import ClassicalHoleDetector
from hrca.vision.tracking import HoleTracker, TrackerSettings

MM = 1e-3


def moved(cell, shift, yaw_deg):
    """The fixture's start pose moved by `shift` [m] (base frame) and turned by `yaw_deg`."""
    start = cell.scene.T_base_fixture()
    turn = quat_exp([0.0, 0.0, 0.5 * np.radians(yaw_deg)])
    return Pose(start.position + np.asarray(shift), quat_multiply(turn, start.quaternion))


@pytest.fixture
def rig():
    cell = SimCell.from_seed(22)
    with SimRGBDCamera(cell, np.random.default_rng(22)) as camera:
        yield cell, camera


def test_the_tracker_follows_a_known_rigid_motion_within_half_a_millimetre(rig):
    cell, camera = rig
    tracker = HoleTracker(ClassicalHoleDetector())
    first = tracker(camera.capture())
    assert first.detected
    assert not first.lost
    assert tracker.tracking
    before = [p.position for p in hole_poses_now(cell)]
    move_bar(cell, moved(cell, [0.004, -0.012, 0.0], 3.0))
    update = tracker(camera.capture())
    assert not update.detected
    assert not update.lost
    truth = hole_poses_now(cell)
    holes = update.detections.by_index()
    assert sorted(holes) == [0, 1, 2]
    assert update.detections.numbered
    assert update.detections.bar.consistent
    for index, hole in holes.items():
        assert np.linalg.norm(truth[index].position - before[index]) > 8 * MM  # it moved
        assert hole.T_base_hole.distance(truth[index])[0] < 0.5 * MM
        assert update.matches[index] > 0.7


def test_the_track_is_lost_when_the_bar_leaves_the_view_and_then_detected_afresh(rig):
    cell, camera = rig
    tracker = HoleTracker(ClassicalHoleDetector())
    tracker(camera.capture())
    move_bar(cell, moved(cell, [0.0, 0.6, 0.0], 0.0))  # far out of the camera's view
    update = tracker(camera.capture())
    assert update.lost
    assert not update.detected
    assert update.reason.startswith("lost:")
    assert not tracker.tracking
    move_bar(cell, moved(cell, [0.0, 0.0, 0.0], 0.0))
    again = tracker(camera.capture())
    assert again.detected
    assert not again.lost


def test_a_fresh_detection_comes_every_k_frames(rig):
    _, camera = rig
    tracker = HoleTracker(ClassicalHoleDetector(), settings=TrackerSettings(redetect_every=2))
    frame = camera.capture()
    detected = [tracker(frame).detected for _ in range(5)]
    assert detected == [True, False, False, True, False]


def test_tracking_needs_a_keyframe_and_the_bars_radius(rig):
    _, camera = rig
    with pytest.raises(InvalidInputError, match="detect a keyframe first"):
        HoleTracker(ClassicalHoleDetector()).track(camera.capture())
    with pytest.raises(InvalidInputError, match="hole radius"):
        HoleTracker(ClassicalHoleDetector(), prior=BarPrior())


@pytest.mark.parametrize(
    "change",
    [{"search_px": 0}, {"min_match": 0.0}, {"min_match": 1.5}, {"redetect_every": 0}],
)
def test_bad_tracker_settings_are_refused(change):
    with pytest.raises(InvalidInputError):
        TrackerSettings(**change)
