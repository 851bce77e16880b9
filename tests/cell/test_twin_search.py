"""The search in the twin: a camera whose calibration is off puts the hole 2 mm from where the
bolt arrives; without the search the insertion fails on the rim, with it (in position mode on
the F/T sensor, and in stiffness mode) the bolt finds the hole, within the safety limits; a
hole too far is given up on with the robot backed off and holding."""

import numpy as np
import pytest
from test_twin_assembly import FakeDetector, assert_safe_hold

from hrca.assembly.run_folder import run_document
from hrca.assembly.search import SearchSettings
from hrca.assembly.task import TaskSettings
from hrca.cell.events import CycleSample, EventBus
from hrca.cell.twin.assembly import assemble_in_twin
from hrca.control.admittance import SafetyLimits
from hrca.experiments.miscalibration import calibration_error
from hrca.geometry import Pose
from hrca.sim.scene import BarGeometry, sample_scene
from hrca.vision.pipeline import ClassicalHoleDetector

SEED = 2002  # with this error its hole comes out 1.85 mm off: the bolt stops on the rim
TIGHT = BarGeometry(clearance=0.0002)


def run(skill, search, events=None):
    return assemble_in_twin(
        skill,
        SEED,
        ClassicalHoleDetector(),
        settings=TaskSettings(search=search),
        bar=TIGHT,
        calibration_error=calibration_error(SEED, 1.0, 0.3),
        events=events,
    )


def test_without_the_search_the_bolt_stops_on_the_rim(skill):
    out = run(skill, None).outcome
    assert not out.success
    assert "not inserted" in out.message


@pytest.mark.parametrize("mode", ["admittance", "stiffness"])
def test_the_search_finds_the_hole_within_the_safety_limits(skill, mode):
    events = EventBus()
    cycles = []
    events.subscribe(lambda e: cycles.append(e) if isinstance(e, CycleSample) else None)
    twin = run(skill, SearchSettings(mode=mode), events)
    out = twin.outcome
    assert out.success, out.message
    assert out.search.found
    assert 0.5e-3 < out.search.distance < 3e-3  # where the camera's error had put it
    assert twin.bolt_in_hole[2] < -0.010  # in the true hole, let go
    assert np.hypot(*twin.bolt_in_hole[:2]) < 0.0005
    # The tool never moved faster than the KTC's speed limit, nor pushed harder than the
    # task's force limit, through the approach, the search, the insertion and the release.
    times = np.array([c.state.time for c in cycles])
    tool = np.array([c.state.tool.position for c in cycles])
    speed = np.linalg.norm(np.diff(tool, axis=0), axis=1) / np.maximum(np.diff(times), 1e-9)
    assert speed.max() < SafetyLimits().speed
    forces = np.vstack([c.wrench.force for c in cycles if c.wrench is not None])
    assert np.linalg.norm(forces, axis=1).max() < 40.0
    # The run folder records the search and the hole as the camera saw it.
    document = run_document(out)
    assert document["search"]["found"]
    np.testing.assert_allclose(document["search"]["distance_m"], out.search.distance, atol=1e-12)
    assert document["T_base_hole_seen"] == out.T_base_hole_seen.to_dict()


def test_a_hole_too_far_is_given_up_on_backed_off_and_held(skill):
    truth = sample_scene(13).hole_poses()[0]
    far = Pose(truth.position + np.array([0.012, 0.0, 0.0]), truth.quaternion)  # 12 mm off
    settings = TaskSettings(search=SearchSettings())
    twin = assemble_in_twin(skill, 13, FakeDetector({0: far}), hole=0, settings=settings)
    assert_safe_hold(twin, "the search found no hole: no opening within 7 mm of the estimate")
    tip = twin.outcome.final_pose.position
    assert tip[2] > truth.position[2] + 0.01  # backed off the bar, holding


def test_after_one_search_the_learner_corrects_the_camera_for_the_next_bar(skill):
    from hrca.assembly.correction import CalibrationLearner

    learner = CalibrationLearner()
    error = calibration_error(4000, 2.0, 0.5)
    settings = TaskSettings(search=SearchSettings())
    runs = [
        assemble_in_twin(
            skill,
            seed,
            ClassicalHoleDetector(),
            settings=settings,
            bar=TIGHT,
            calibration_error=error,
            learner=learner,
        )
        for seed in (4000, 4001)
    ]
    first, second = (run.outcome for run in runs)
    assert first.success
    assert second.success
    assert first.search is not None
    assert first.search.found
    assert second.search is None  # the next bar's hole corrected: no search needed
    assert runs[1].localization_error < 0.3 * runs[0].localization_error
