"""The classical baseline: dark elliptic spots in synthetic images, and holes of rendered
frames through the same 3-D step, measured against the ground truth."""

import cv2
import numpy as np
import pytest

from hrca.errors import InvalidInputError
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.depth_noise import D435_NOISE
from hrca.sim.scene import PlacementRanges
from hrca.vision.classical import ClassicalSettings, detect_holes, find_openings

MM = 1e-3


def grey_image(value=170):
    return np.full((480, 640, 3), value, dtype=np.uint8)


def test_a_dark_ellipse_is_an_opening_and_lines_and_large_regions_are_not():
    image = grey_image()
    cv2.ellipse(image, (200, 240), (6, 4), 10.0, 0.0, 360.0, (90, 90, 90), -1)
    cv2.line(image, (300, 100), (300, 300), (60, 60, 60), 2)  # an edge of the fixture
    cv2.rectangle(image, (400, 200), (560, 330), (60, 60, 60), -1)  # a dark part
    openings = find_openings(image)
    assert len(openings) == 1
    (u, v), (a, b), _ = openings[0].ellipse
    assert np.hypot(u - 200, v - 240) < 0.5
    assert sorted((a, b)) == pytest.approx([9.0, 13.0], abs=1.0)  # OpenCV draws ±½ px more
    assert openings[0].contrast == pytest.approx(80.0, abs=5.0)
    assert openings[0].mask.sum() == pytest.approx(np.pi * a * b / 4, rel=0.25)
    assert find_openings(grey_image()) == []


def test_bad_images_and_settings_are_refused():
    with pytest.raises(InvalidInputError, match="uint8"):
        find_openings(np.zeros((480, 640, 3)))
    with pytest.raises(InvalidInputError, match=r"\(H, W, 3\)"):
        find_openings(np.zeros((480, 640), dtype=np.uint8))
    with pytest.raises(InvalidInputError, match="edge_level"):
        ClassicalSettings(edge_level=1.0)


@pytest.fixture(scope="module")
def frames():
    """(cell, frame) of four scenes under D435 noise."""
    captured = []
    for seed in (10, 11, 12, 13):
        cell = SimCell.from_seed(seed)
        with SimRGBDCamera(cell, np.random.default_rng(seed), D435_NOISE, False) as camera:
            captured.append((cell, camera.capture()))
    return captured


def test_classical_baseline_finds_and_numbers_the_holes_of_rendered_frames(frames):
    errors = []
    for cell, frame in frames:
        detections = detect_holes(frame)
        assert detections.numbered
        assert [h.index for h in detections.holes] == [0, 1, 2]
        for hole, truth in zip(detections.holes, cell.scene.hole_poses(), strict=True):
            errors.append(hole.T_base_hole.distance(truth)[0])
            assert hole.T_base_hole.rotation_matrix[:, 2] @ truth.rotation_matrix[:, 2] > np.cos(
                np.radians(3.0)
            )
    assert np.median(errors) < 1 * MM  # the goal
    assert np.median(errors) < 0.4 * MM  # what it is (docs/localization.md)
    assert max(errors) < 1 * MM


def test_a_frame_without_the_bar_gives_no_holes():
    cell = SimCell.from_seed(5, ranges=PlacementRanges(x=(1.1, 1.1)))
    with SimRGBDCamera(cell, np.random.default_rng(5), D435_NOISE, False) as camera:
        frame = camera.capture()
    detections = detect_holes(frame)
    assert detections.holes == ()
    assert not detections.numbered


def test_corrupt_depth_in_a_frame_is_a_clear_error(frames):
    _, frame = frames[0]
    broken = frame.depth.copy()
    broken[100, 100] = np.nan
    bad = type(frame)(frame.color, broken, frame.intrinsics, frame.time, frame.T_base_camera)
    with pytest.raises(InvalidInputError, match="NaN"):
        detect_holes(bad)
