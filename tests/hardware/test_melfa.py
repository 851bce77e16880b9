"""MelfaRobot against the fake controller: the Mxt exchange, unit and angle conversions,
step limits, and lost, late, duplicated, reordered and malformed replies."""

import itertools
import math

import numpy as np
import pytest
from hardware_fakes import FakeMelfa, melfa_robot, wait_for
from scipy.spatial.transform import Rotation

from hrca.devices import RobotMode
from hrca.errors import DeviceError, InvalidInputError, UnreachablePoseError
from hrca.geometry import Pose, quat_angle
from hrca.hardware.melfa import (
    ControllerType,
    MelfaRobot,
    abc_to_quaternion,
    quaternion_to_abc,
)


def shifted(pose: Pose, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> Pose:
    return Pose(pose.position + np.array([dx, dy, dz]), pose.quaternion)


def test_abc_is_rz_ry_rx_of_the_fixed_base_axes():
    rng = np.random.default_rng(3)
    for abc in rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], (50, 3)):
        q = abc_to_quaternion(abc)
        expected = Rotation.from_euler("xyz", abc).as_quat()  # extrinsic: Rz(c) Ry(b) Rx(a)
        assert quat_angle(q, np.roll(expected, 1)) < 1e-9
        assert quat_angle(abc_to_quaternion(quaternion_to_abc(q)), q) < 1e-9
    # A = 180°: the tool z axis points down; C = 90°: tool x along base y.
    down = Pose([0, 0, 0], abc_to_quaternion((math.pi, 0, 0))).rotation_matrix
    np.testing.assert_allclose(down[:, 2], [0, 0, -1], atol=1e-12)
    turned = Pose([0, 0, 0], abc_to_quaternion((0, 0, math.pi / 2))).rotation_matrix
    np.testing.assert_allclose(turned[:, 0], [0, 1, 0], atol=1e-12)


def test_gimbal_lock_keeps_the_rotation():
    q = abc_to_quaternion((0.3, math.pi / 2, -0.2))
    abc = quaternion_to_abc(q)
    assert abc[0] == 0.0
    assert abc[1] == pytest.approx(math.pi / 2)
    assert quat_angle(abc_to_quaternion(abc), q) < 1e-6


def test_period_follows_the_controller():
    assert ControllerType.CR800.period == 0.0035
    assert ControllerType.Q.period == 0.0071


def test_connect_starts_with_null_and_reads_the_feedback(fake_melfa, robot):
    state = robot.state()
    assert fake_melfa.received[0]["command"] == 0
    np.testing.assert_allclose(state.tool.position, [0.4, 0.0, 0.4], atol=1e-6)
    assert quat_angle(state.tool.quaternion, [0.0, 1.0, 0.0, 0.0]) < 1e-6
    np.testing.assert_allclose(state.joints, [0.4, 0.0, 0.4, math.pi, 0.0, 0.0], atol=1e-6)
    assert robot.period == 0.0035


def test_moves_are_absolute_in_mm_with_increasing_counters_and_end_on_close(fake_melfa):
    with melfa_robot(fake_melfa) as robot:
        start = robot.state().tool
        for k in range(1, 21):
            state = robot.command(shifted(start, dx=0.0005 * k, dz=-0.0002 * k))
        np.testing.assert_allclose(state.tool.position, [0.41, 0.0, 0.396], atol=1e-6)
        assert state.joint_velocities[0] == pytest.approx(0.0005 / 0.0035, rel=1e-3)
    moves = [r for r in fake_melfa.received if r["command"] == 1]
    assert len(moves) == 20
    assert moves[-1]["pose"][:3] == pytest.approx((410.0, 0.0, 396.0), abs=1e-3)
    assert all(abs(m["pose"][3] - math.pi) < 1e-6 for m in moves)  # no 2π flips at A = π
    assert all(m["sflg"] == (7, 0) for m in moves)  # posture flags kept from the feedback
    assert wait_for(lambda: fake_melfa.received[-1]["command"] == 255)
    counters = [r["c_count"] for r in fake_melfa.received]
    assert all(b == a + 1 for a, b in itertools.pairwise(counters))
    assert fake_melfa.errors == []
    figures = robot.statistics()
    assert figures.cycles == figures.answered == len(fake_melfa.received) - 1


def test_a_step_beyond_the_limit_is_never_sent(fake_melfa, robot):
    start = robot.state().tool
    robot.command(shifted(start, dy=0.0008))
    with pytest.raises(UnreachablePoseError, match=r"at most 1\.00 mm"):
        robot.command(shifted(start, dy=0.0008 + 0.0015))
    last = fake_melfa.received[-1]
    assert last["pose"][1] == pytest.approx(0.8, abs=1e-4)  # the previous target again
    assert max(abs(r.get("pose", (0, 0))[1]) for r in fake_melfa.received) < 0.81
    robot.command(shifted(start, dy=0.0016))  # within a step of the last command: fine


def test_joint_targets_and_joint_limits(fake_melfa, robot):
    joints = robot.state().joints
    target = joints + np.array([0.005, 0, 0, 0, 0, 0])
    state = robot.command_joints(target)
    assert fake_melfa.received[-1]["send_type"] == 2
    np.testing.assert_allclose(state.joints, target, atol=1e-6)
    with pytest.raises(UnreachablePoseError, match="moves"):
        robot.command_joints(target + 0.05)
    np.testing.assert_allclose(fake_melfa.received[-1]["joints"][:6], target, atol=1e-6)


def test_a_lost_reply_is_counted_and_the_link_goes_on(fake_melfa, robot):
    start = robot.state().tool
    fake_melfa.inject("drop")
    for k in range(1, 6):
        robot.command(shifted(start, dx=0.0002 * k))
    figures = robot.statistics()
    assert figures.lost == 1
    assert figures.answered == figures.cycles - 1
    np.testing.assert_allclose(robot.state().tool.position[0], 0.401, atol=1e-6)


def test_replies_lost_in_a_row_stop_the_robot(fake_melfa, robot):
    start = robot.state().tool
    fake_melfa.inject("drop", 3)
    robot.command(shifted(start, dx=0.0002))
    robot.command(shifted(start, dx=0.0004))
    with pytest.raises(DeviceError, match="3 replies in a row lost"):
        robot.command(shifted(start, dx=0.0006))
    sent = len(fake_melfa.received)
    with pytest.raises(DeviceError, match="has stopped"):
        robot.command(shifted(start, dx=0.0008))
    assert robot.hold().tool is robot.state().tool
    assert len(fake_melfa.received) == sent  # nothing more is sent after the stop


def test_joint_velocities_span_the_cycles_between_two_replies(fake_melfa, robot):
    start = robot.state()
    fake_melfa.inject("drop")
    robot.command(shifted(start.tool, dx=0.0002))  # lost: the state stays
    assert robot.state() is start
    state = robot.command(shifted(start.tool, dx=0.0005))
    expected = (state.joints - start.joints) / (2 * robot.period)  # two counter steps
    np.testing.assert_allclose(state.joint_velocities, expected, atol=1e-9)
    assert state.joint_velocities[0] == pytest.approx(0.0005 / 0.007, rel=1e-3)


def test_late_reply_is_counted_and_its_feedback_used(fake_melfa, robot):
    start = robot.state().tool
    robot.command(shifted(start, dx=0.0002))
    fake_melfa.inject("late")
    robot.command(shifted(start, dx=0.0004))  # its reply comes only with the next one
    robot.command(shifted(start, dx=0.0006))
    figures = robot.statistics()
    assert (figures.lost, figures.late, figures.reordered) == (1, 1, 0)
    np.testing.assert_allclose(robot.state().tool.position[0], 0.4006, atol=1e-6)


def test_duplicated_reply_is_ignored(fake_melfa, robot):
    start = robot.state().tool
    fake_melfa.inject("duplicate")
    for k in range(1, 4):
        robot.command(shifted(start, dx=0.0002 * k))
    figures = robot.statistics()
    assert figures.duplicated == 1
    assert figures.lost == 0
    np.testing.assert_allclose(robot.state().tool.position[0], 0.4006, atol=1e-6)


def test_reordered_reply_is_ignored(fake_melfa, robot):
    start = robot.state().tool
    robot.command(shifted(start, dx=0.0002))
    fake_melfa.inject("reorder")
    robot.command(shifted(start, dx=0.0004))  # its reply comes after the next one
    robot.command(shifted(start, dx=0.0006))
    robot.command(shifted(start, dx=0.0008))
    figures = robot.statistics()
    assert (figures.lost, figures.reordered, figures.late) == (1, 1, 0)
    np.testing.assert_allclose(robot.state().tool.position[0], 0.4008, atol=1e-6)


@pytest.mark.parametrize(
    ("kind", "message"),
    [("short", "196 bytes expected, got 100"), ("nan", "NaN"), ("bad_command", "command = 7")],
)
def test_malformed_reply_is_rejected(fake_melfa, robot, kind, message):
    start = robot.state().tool
    fake_melfa.inject(kind)
    robot.command(shifted(start, dx=0.0002))
    robot.command(shifted(start, dx=0.0004))
    figures = robot.statistics()
    assert (figures.malformed, figures.lost) == (1, 1)
    assert message in robot.last_error
    np.testing.assert_allclose(robot.state().tool.position[0], 0.4004, atol=1e-6)


def test_malformed_replies_in_a_row_stop_with_the_reason(fake_melfa, robot):
    start = robot.state().tool
    fake_melfa.inject("short", 3)
    with pytest.raises(DeviceError, match="196 bytes expected"):  # noqa: PT012
        for k in range(1, 4):
            robot.command(shifted(start, dx=0.0002 * k))


def test_no_controller_gives_a_clear_error():
    with FakeMelfa() as fake:
        fake.silence()
        robot = melfa_robot(fake, connect_timeout=0.1)
        with pytest.raises(DeviceError, match="no reply from the MELFA controller"):
            robot.connect()
    with pytest.raises(DeviceError, match="not connected"):
        robot.state()


def test_stiffness_mode_is_the_robot_programs(fake_melfa):
    k = [800.0, 800.0, 400.0, 20.0, 20.0, 20.0]
    with melfa_robot(fake_melfa) as robot:
        with pytest.raises(DeviceError, match="set by the robot program"):
            robot.set_mode(RobotMode.STIFFNESS, k)
        robot.set_mode(RobotMode.POSITION)
    with melfa_robot(fake_melfa, program_stiffness=k) as robot:
        robot.set_mode(RobotMode.STIFFNESS, k)
        assert robot.mode is RobotMode.STIFFNESS
        with pytest.raises(DeviceError, match="change CmpG"):
            robot.set_mode(RobotMode.STIFFNESS, [2 * v for v in k])
        with pytest.raises(InvalidInputError):
            robot.set_mode(RobotMode.STIFFNESS)


def test_bad_arguments():
    with pytest.raises(InvalidInputError, match="joint_limits"):
        MelfaRobot("127.0.0.1", np.zeros((6, 2)))
    with pytest.raises(InvalidInputError, match="max_lost"):
        MelfaRobot("127.0.0.1", [[-1, 1]] * 6, max_lost=0)
