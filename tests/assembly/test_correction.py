"""The calibration learner: from found against seen holes, the camera's error back."""

import json

import numpy as np
import pytest

from hrca.assembly.correction import CalibrationLearner
from hrca.errors import FileFormatError
from hrca.geometry import Pose, quat_angle, quat_exp

#: A calibration that is off: 1.5 mm and 0.4° (as seen at the holes, base frame).
ERROR = Pose([0.0012, -0.0008, 0.0004], quat_exp(0.5 * np.radians(0.4) * np.array([0.6, 0.0, 0.8])))


def holes_on_the_table(rng, n):
    """n hole centres (n, 3) [m] spread over 40 cm × 40 cm of the table, at one height: the
    corners first, then at random."""
    corners = [[0.3, -0.2], [0.7, -0.2], [0.3, 0.2], [0.7, 0.2]]
    xy = np.vstack(
        (corners, np.column_stack((rng.uniform(0.3, 0.7, n), rng.uniform(-0.2, 0.2, n))))
    )
    return np.column_stack((xy[:n], np.full(n, 0.12)))


def learner_of(found, error=ERROR):
    """A learner that saw `error`⁻¹ of each found hole (the camera that is off)."""
    learner = CalibrationLearner()
    for p in found:
        seen = error.inverse() @ Pose(p)
        learner.observe(seen, Pose(p))
    return learner


def test_without_observations_the_camera_is_taken_as_it_is():
    learner = CalibrationLearner()
    hole = Pose([0.5, 0.0, 0.12])
    assert learner.correction().observations == 0
    assert learner.apply(hole).distance(hole) == (0.0, 0.0)


def test_holes_spread_over_the_table_give_back_the_rigid_error(rng):
    found = holes_on_the_table(rng, 8)
    correction = learner_of(found).correction()
    assert correction.observations == 8
    assert quat_angle(correction.transform.quaternion, ERROR.quaternion) < 1e-9
    np.testing.assert_allclose(correction.transform.position, ERROR.position, atol=1e-9)  # [m]
    elsewhere = Pose([0.52, 0.03, 0.12])
    seen = ERROR.inverse() @ elsewhere
    assert learner_of(found).apply(seen).distance(elsewhere)[0] < 1e-9


def test_holes_of_one_bar_give_the_mean_offset_only():
    line = np.array([[0.44, 0.0, 0.12], [0.50, 0.0, 0.12], [0.56, 0.0, 0.12]])
    correction = learner_of(line).correction()
    assert correction.angle == 0.0  # the turn about their line is unknown
    offsets = [p - (ERROR.inverse() @ Pose(p)).position for p in line]
    np.testing.assert_allclose(correction.transform.position, np.mean(offsets, axis=0), atol=1e-12)


def test_an_implausible_observation_is_refused_and_a_reset_forgets(rng):
    learner = CalibrationLearner(max_shift=0.01)
    learner.observe(Pose([0.5, 0.0, 0.12]), Pose([0.53, 0.0, 0.12]))  # 3 cm: a wrong hole
    assert learner.correction().observations == 0
    good = learner_of(holes_on_the_table(rng, 4))
    assert good.correction().observations == 4
    good.reset()
    assert good.correction().observations == 0


@pytest.mark.parametrize("name", ["max_shift", "max_angle", "min_spread"])
def test_bad_bounds_are_refused(name):
    from hrca.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=name):
        CalibrationLearner(**{name: -1.0})


def test_a_saved_learner_loads_with_the_same_correction(tmp_path):
    learner = learner_of(holes_on_the_table(np.random.default_rng(4), 5))
    learner.save(tmp_path / "correction.json")
    loaded = CalibrationLearner.load(tmp_path / "correction.json")
    a, b = learner.correction(), loaded.correction()
    assert b.observations == a.observations == 5
    # Refitted from the stored centres along the same path: equal within round-off.
    np.testing.assert_allclose(b.transform.position, a.transform.position, atol=1e-12)
    np.testing.assert_allclose(b.transform.quaternion, a.transform.quaternion, atol=1e-12)
    assert (loaded.max_shift, loaded.max_angle) == (learner.max_shift, learner.max_angle)


def test_a_bad_correction_file_is_refused_naming_the_field(tmp_path):
    document = learner_of(holes_on_the_table(np.random.default_rng(4), 2)).to_dict()
    document["observations"][1]["found_m"] = [0.5, float("nan"), 0.1]
    path = tmp_path / "correction.json"
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match=r"observations\[1\]\.found_m"):
        CalibrationLearner.load(path)
