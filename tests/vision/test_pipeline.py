"""The detectors of the task: both fit the bar jointly by default, with the cell's bar, and a
prior without the hole radius leaves each hole on its own."""

import numpy as np
import pytest

from hrca.errors import InvalidInputError
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.depth_noise import D435_NOISE
from hrca.sim.scene import BarGeometry
from hrca.vision.classical import detect_holes
from hrca.vision.detections import BarPrior
from hrca.vision.model import shipped_model
from hrca.vision.pipeline import (
    CELL_BAR,
    ClassicalHoleDetector,
    LearnedHoleDetector,
    make_detector,
)

MM = 1e-3


@pytest.fixture(scope="module")
def scene():
    """(cell, frame) of one scene under D435 noise."""
    cell = SimCell.from_seed(21)
    with SimRGBDCamera(cell, np.random.default_rng(21), D435_NOISE, False) as camera:
        return cell, camera.capture()


def test_the_cell_bar_is_the_twins_bar():
    bar = BarGeometry()
    assert (CELL_BAR.n_holes, CELL_BAR.hole_spacing) == (bar.n_holes, bar.hole_spacing)
    assert CELL_BAR.hole_radius == pytest.approx(bar.hole_radius, abs=1e-12)
    assert make_detector("classical").prior is CELL_BAR
    assert make_detector("classical", joint_fit=False).prior == BarPrior()
    with pytest.raises(InvalidInputError, match="learned"):
        make_detector("sift")


def test_the_classical_detector_fits_the_bar_unless_told_not_to(scene):
    cell, frame = scene
    joint = ClassicalHoleDetector()(frame)
    assert joint.bar is not None
    assert joint.bar.consistent
    assert joint.holes == tuple(f.hole for f in joint.bar.holes)
    alone = ClassicalHoleDetector(prior=BarPrior())(frame)
    assert alone.bar is None
    for hole, plain in zip(alone.holes, detect_holes(frame).holes, strict=True):
        np.testing.assert_array_equal(hole.T_base_hole.as_array(), plain.T_base_hole.as_array())
    for hole, truth in zip(joint.holes, cell.scene.hole_poses(), strict=True):
        assert hole.T_base_hole.distance(truth)[0] < 0.5 * MM


def test_the_learned_detector_fits_the_bar(scene):
    cell, frame = scene
    detections = LearnedHoleDetector(shipped_model().model)(frame)
    assert detections.numbered
    assert detections.bar is not None
    assert detections.bar.consistent
    assert [h.index for h in detections.holes] == [0, 1, 2]
    for hole, truth in zip(detections.holes, cell.scene.hole_poses(), strict=True):
        assert hole.T_base_hole.distance(truth)[0] < 1 * MM
