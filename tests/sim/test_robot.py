"""The simulated arm: poses are reached, and what cannot be reached is refused, not tried."""

import numpy as np
import pytest

from hrca.control.motion import move_to
from hrca.devices import RobotMode
from hrca.errors import InvalidInputError, UnreachablePoseError
from hrca.geometry import Pose, quat_exp, quat_multiply
from hrca.sim.arm import FOREARM, JOINT_LIMITS, UPPER_ARM

DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def follow(robot, poses, accepted):
    """Command each pose in turn, appending those the robot took to `accepted`."""
    for pose in poses:
        robot.command(pose)
        accepted.append(pose)


@pytest.mark.parametrize(
    ("position", "tilt"),
    [
        ([0.45, 0.00, 0.30], [0.0, 0.0, 0.0]),
        ([0.55, 0.15, 0.20], [0.2, 0.0, 0.0]),
        ([0.35, -0.25, 0.35], [0.0, -0.3, 0.2]),
        ([0.65, -0.05, 0.18], [0.0, 0.25, 0.0]),
        ([0.30, 0.30, 0.45], [0.3, 0.3, 0.0]),
    ],
)
def test_commanded_poses_are_reached_at_rest(robot, position, tilt):
    goal = Pose(position, quat_multiply(quat_exp(0.5 * np.array(tilt)), DOWN))
    state = move_to(robot, goal)
    distance, angle = state.tool.distance(goal)
    assert distance <= 1e-4
    assert np.degrees(angle) <= 0.05
    assert np.linalg.norm(state.joint_velocities) < 1e-3


def test_state_reports_time_pose_and_joints(robot):
    before = robot.state()
    after = robot.command(before.tool)
    assert after.time == pytest.approx(before.time + robot.period, abs=1e-3)
    assert after.joints.shape == (6,)
    assert robot.period == pytest.approx(0.0035)
    assert np.allclose(robot.joint_limits, JOINT_LIMITS, rtol=0, atol=1e-9)


def test_a_jump_is_refused_and_the_robot_holds(robot):
    start = robot.state().tool
    with pytest.raises(UnreachablePoseError, match=r"at most 10\.0 mm"):
        robot.command(start @ Pose([0.05, 0.0, 0.0]))
    for _ in range(50):
        state = robot.command(start)
    assert state.tool.distance(start)[0] < 1e-6


def test_a_pose_beyond_reach_is_refused_at_the_edge_without_a_wild_motion(robot):
    start = robot.state().tool
    far = Pose([1.6, 0.0, 0.3], start.quaternion)
    path = [
        Pose(start.position + s * (far.position - start.position), start.quaternion)
        for s in np.linspace(0, 1, 400)[1:]
    ]
    accepted = [start]
    with pytest.raises(UnreachablePoseError, match="no joint solution"):
        follow(robot, path, accepted)
    last = accepted[-1]
    reach = UPPER_ARM + FOREARM + 0.3
    held = robot.state()
    assert np.linalg.norm(held.tool.position) < reach
    for _ in range(100):
        held = robot.command(last)
    assert held.tool.distance(last)[0] < 1e-4
    assert np.all(held.joints >= JOINT_LIMITS[:, 0])
    assert np.all(held.joints <= JOINT_LIMITS[:, 1])


def test_joint_limits_are_respected(robot):
    """A pose behind the base needs the waist past its range from this branch: refused."""
    start = robot.state().tool
    circle = [
        Pose([0.45 * np.cos(a), 0.45 * np.sin(a), 0.3], start.quaternion)
        for a in np.linspace(0, 2 * np.pi, 800)[1:]
    ]
    with pytest.raises(UnreachablePoseError):
        follow(robot, circle, [])
    assert np.all(np.abs(robot.state().joints[0]) <= JOINT_LIMITS[0, 1] + 1e-6)


def test_stiffness_mode_holds_and_complies(robot, cell):
    start = robot.state().tool
    robot.set_mode(RobotMode.STIFFNESS, [1000, 1000, 1000, 50, 50, 50])
    for _ in range(100):
        robot.command(start)
    assert robot.state().tool.distance(start)[0] < 1e-4
    cell.push([5.0, 0.0, 0.0])
    for _ in range(400):
        state = robot.command(start)
    # 5 N on a 1000 N/m spring: 5 mm, along the push.
    deflection = state.tool.position - start.position
    assert deflection[0] == pytest.approx(0.005, rel=0.05)
    cell.push(np.zeros(3))
    robot.set_mode(RobotMode.POSITION)
    for _ in range(100):
        state = robot.command(robot.state().tool)
    assert np.linalg.norm(state.joint_velocities) < 1e-2


def test_bad_commands_are_rejected(robot):
    with pytest.raises(InvalidInputError, match="needs a Pose"):
        robot.command(np.zeros(7))
    with pytest.raises(InvalidInputError, match="needs the stiffness"):
        robot.set_mode(RobotMode.STIFFNESS)
    with pytest.raises(InvalidInputError, match="≥ 0"):
        robot.set_mode(RobotMode.STIFFNESS, [-1, 0, 0, 0, 0, 0])
