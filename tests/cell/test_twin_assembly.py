"""The task in the twin: a full run from pedal to release, turned bars, and each failure
ending in a safe hold with its message."""

import numpy as np
import pytest

from hrca.assembly.task import Step, TaskSettings
from hrca.cell.twin.assembly import assemble_in_twin
from hrca.geometry import Pose
from hrca.sim.scene import PlacementRanges
from hrca.vision.detections import HoleDetections, HoleEstimate
from hrca.vision.pipeline import ClassicalHoleDetector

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
    from hrca.sim.scene import sample_scene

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
    from hrca.sim.scene import sample_scene

    truth = sample_scene(14).hole_poses()[0]
    deep = Pose(truth.position - np.array([0.0, 0.0, 0.012]), truth.quaternion)
    run = assemble_in_twin(skill, 14, FakeDetector({0: deep}), hole=0)
    assert_safe_hold(run, "not inserted")
    assert "could not back off" not in caplog.text
    assert run.outcome.final_pose.position[2] > truth.position[2] + 0.002
