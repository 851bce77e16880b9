"""The task in the twin: a full run from pedal to release, turned bars, and each failure
ending in a safe hold with its message."""

import numpy as np
import pytest

from hrca.assembly.task import Step, TaskSettings
from hrca.cell.twin.assembly import assemble_in_twin
from hrca.geometry import Pose
from hrca.sim.scene import PlacementRanges, sample_scene
from hrca.vision.detections import HoleDetections, HoleEstimate
from hrca.vision.localize import number_holes
from hrca.vision.pipeline import CELL_BAR, ClassicalHoleDetector

VISION = ClassicalHoleDetector()


def test_a_full_run_from_pedal_to_release(skill):
    run = assemble_in_twin(skill, 11, VISION, hole=1)
    out = run.outcome
    assert out.success, out.message
    assert [r.step for r in out.log] == ["wait_for_bar", "localize", "insert", "hold", "release"]
    assert run.localization_error < 0.001
    assert run.final_error < 0.002
    assert out.hold_displacement < 0.002  # the bolt stays put under the bar and the nut
    assert run.bolt_released
    assert run.bolt_in_hole[2] < -0.010  # let go, it stays in the hole (on its collar)
    assert np.hypot(*run.bolt_in_hole[:2]) < 0.0005
    assert out.final_pose.position[2] > run.outcome.T_base_hole.position[2] + 0.04  # retracted
    assert all(r.end >= r.start for r in out.log)


def test_with_the_steps_seen_by_the_cell_the_worker_needs_no_pedal(skill):
    """The worker's hand carries the bar in and adds the parts in view, pressing nothing; the
    scene signal moves the task on, and the guard never stops the robot for its own tool."""
    from hrca.cell.events import EventBus, SafetyStop, StepChanged
    from hrca.cell.scene_steps import SceneStepSettings

    events, seen = EventBus(), []
    events.subscribe(seen.append)
    run = assemble_in_twin(
        skill, 11, VISION, hole=1, events=events, scene_steps=SceneStepSettings()
    )
    assert run.outcome.success, run.outcome.message
    assert run.in_true_hole
    steps = [e.step for e in seen if isinstance(e, StepChanged)]
    assert steps == ["wait_for_bar", "localize", "insert", "hold", "release", "done"]
    assert not any(isinstance(e, SafetyStop) for e in seen)


@pytest.mark.parametrize("yaw", [-30.0, 30.0])
def test_a_bar_turned_30_degrees_is_still_assembled_along_the_hole_axis(skill, yaw):
    ranges = PlacementRanges(yaw_deg=(yaw, yaw))
    run = assemble_in_twin(skill, 12, VISION, hole=2, ranges=ranges)
    assert run.outcome.success, run.outcome.message
    assert run.bar_yaw_deg == pytest.approx(yaw, abs=1e-6)
    assert run.approach_angle_deg < 3.0


class FakeDetector:
    """Reports the holes it is given (T_base_hole) or none."""

    def __init__(self, poses):
        self.poses = poses

    def __call__(self, frame):
        holes = tuple(
            HoleEstimate(
                T_camera_hole=pose,
                T_base_hole=pose,
                radius=0.00425,
                rms_residual=0.0,
                n_points=100,
                plane_rms=0.0,
                plane_inliers=100,
                confidence=1.0,
                mask_pixels=200,
                index=i,
            )
            for i, pose in self.poses.items()
        )
        return HoleDetections(holes, (), True)


class FakeBarDetector:
    """Reports the holes it is given ({index: (T_base_hole, radius)}), numbered and fitted
    jointly to the cell's bar as the cell's detectors do (the camera at the base frame)."""

    def __init__(self, holes):
        self.holes = holes

    def __call__(self, frame):
        found = [
            HoleEstimate(
                T_camera_hole=pose,
                T_base_hole=pose,
                radius=radius,
                rms_residual=0.0,
                n_points=100,
                plane_rms=0.0,
                plane_inliers=100,
                confidence=0.9,
                mask_pixels=200,
                mask_index=i,
            )
            for i, (pose, radius) in self.holes.items()
        ]
        return number_holes(found, prior=CELL_BAR)


#: A workspace the skill's movement always leaves: the run stops once the target is located.
NOWHERE = TaskSettings(workspace=((0.0, 0.0, 0.0), (1e-3, 1e-3, 1e-3)))


def sideways(seed, index, mm):
    """The true hole `index` of scene `seed`, moved `mm` across the bar."""
    scene = sample_scene(seed)
    hole = scene.hole_poses()[index]
    return Pose(hole.position + 1e-3 * mm * scene.T_base_bar.rotation_matrix[:, 1], hole.quaternion)


def test_a_mask_too_large_on_the_target_is_flagged_and_the_hole_predicted_from_the_others(skill):
    """The twin's one failure of the 500 trials, replayed: the target's mask too large (radius
    5.4 mm for 4.25, the centre 2 mm off, beyond the chamfer's capture). Its pose comes from
    the other two holes and the bar's line; the bolt goes in without a search."""
    truth = sample_scene(15).hole_poses()
    holes = {0: (truth[0], 0.00425), 1: (sideways(15, 1, 2.0), 0.0054), 2: (truth[2], 0.00425)}
    run = assemble_in_twin(skill, 15, FakeBarDetector(holes), hole=1)
    out = run.outcome
    assert out.success, out.message
    assert out.detections.bar.outliers == (1,)
    assert "target hole 1, predicted from holes 0, 2 and the bar's geometry" in out.log[1].message
    assert run.localization_error < 1e-6  # the truth's own line, from exact holes 0 and 2
    assert out.search is None


def test_an_unseen_target_is_predicted_from_the_bar_and_untrusted_holes_hold(skill):
    """Holes 0 and 2 seen: hole 1 is where the bar says. Holes that disagree with the bar's
    geometry (an end hole 4 mm off the line, the right radius): no hole is trusted, the robot
    holds; so it does for an outlier only one hole can place."""
    truth = sample_scene(16).hole_poses()
    seen = assemble_in_twin(
        skill,
        16,
        FakeBarDetector({0: (truth[0], 0.00425), 2: (truth[2], 0.00425)}),
        hole=1,
        settings=NOWHERE,  # stop once the target is located
    )
    assert (
        "target hole 1, predicted from holes 0, 2 and the bar's geometry (hole 1 not seen)"
        in seen.outcome.log[1].message
    )
    assert seen.outcome.T_base_hole.distance(truth[1])[0] < 1e-9
    inconsistent = {
        0: (sideways(16, 0, 4.0), 0.00425),
        1: (truth[1], 0.00425),
        2: (truth[2], 0.00425),
    }
    run = assemble_in_twin(skill, 16, FakeBarDetector(inconsistent), hole=2)
    assert_safe_hold(
        run, "localize: hole 2 cannot be trusted: the holes seen disagree with the bar's geometry"
    )
    assert run.outcome.commanded.shape == (0, 3)  # it never moved towards the hole
    alone = {0: (truth[0], 0.00425), 2: (sideways(16, 2, 2.0), 0.0054)}
    run = assemble_in_twin(skill, 16, FakeBarDetector(alone), hole=2)
    assert_safe_hold(run, "fewer than two holes agree with the bar to place it")


def assert_safe_hold(run, message):
    out = run.outcome
    assert not out.success
    assert out.step is Step.FAILED
    assert message in out.message
    assert out.final_pose is not None


def test_no_hole_found_holds(skill):
    run = assemble_in_twin(skill, 13, FakeDetector({}))
    assert_safe_hold(run, "no hole found")


def test_the_chosen_hole_not_visible_holds(skill):
    far = Pose([0.5, 0.0, 0.12])
    run = assemble_in_twin(skill, 13, FakeDetector({0: far}), hole=2)
    assert_safe_hold(run, "hole 2 is not visible (found: [0])")


def test_a_goal_out_of_reach_holds(skill):
    run = assemble_in_twin(skill, 13, FakeDetector({0: Pose([1.6, 0.0, 0.12])}), hole=0)
    assert_safe_hold(run, "out of reach")


def test_the_force_limit_backs_off_and_holds(skill):
    """A hole reported 4 mm off: the bolt lands on the bar, the contact force passes the
    limit, the robot backs off along the axis and holds."""
    truth = sample_scene(13).hole_poses()[1]
    wrong = Pose(truth.position + np.array([0.004, 0.0, 0.0]), truth.quaternion)
    settings = TaskSettings(force_limit=6.0)
    run = assemble_in_twin(skill, 13, FakeDetector({1: wrong}), hole=1, settings=settings)
    assert_safe_hold(run, "above the 6 N limit; backed off 20 mm")
    tip = run.outcome.final_pose.position
    assert tip[2] > truth.position[2] + 0.01  # off the bar, above it


def test_a_pedal_timeout_holds(skill):
    """Nobody presses the pedal once the bolt is held."""
    from hrca.cell.twin import assembly as twin

    class Idle(twin.SimulatedWorker):
        def on_step(self, step):
            if step != "hold":
                super().on_step(step)

    original = twin.SimulatedWorker
    twin.SimulatedWorker = Idle
    try:
        run = assemble_in_twin(skill, 13, VISION, hole=0, settings=TaskSettings(pedal_timeout=2.0))
    finally:
        twin.SimulatedWorker = original
    assert_safe_hold(run, "no pedal press within 2 s waiting for the second bar and the nut")
    assert np.isfinite(run.outcome.final_pose.position).all()


def test_not_deep_enough_backs_off_and_holds(skill, caplog):
    """A hole reported 12 mm deeper than it is: the bolt stops short of the expected depth;
    the robot backs off from where it was commanded, out of the hole, and holds."""
    truth = sample_scene(14).hole_poses()[0]
    deep = Pose(truth.position - np.array([0.0, 0.0, 0.012]), truth.quaternion)
    run = assemble_in_twin(skill, 14, FakeDetector({0: deep}), hole=0)
    assert_safe_hold(run, "not inserted")
    assert "could not back off" not in caplog.text
    assert run.outcome.final_pose.position[2] > truth.position[2] + 0.002
