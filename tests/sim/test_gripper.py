"""The twin's gripper: a weld that holds the bolt exactly, lets it go, and takes it again
where it is."""

import numpy as np
import pytest

from hrca.control.motion import move_to, straight_line
from hrca.devices import RobotMode
from hrca.errors import DeviceError
from hrca.geometry import cross, quat_rotate
from hrca.sim.cell import SimCell
from hrca.sim.ft_sensor import ForceTorqueModel, SimForceTorqueSensor
from hrca.sim.gripper import SimGripper
from hrca.sim.robot import SimRobot

G = 9.81
STIFFNESS = [500.0, 500.0, 800.0, 20.0, 20.0, 20.0]


def insert(cell: SimCell, robot: SimRobot) -> None:
    """Descend in stiffness mode onto the target hole to 15 mm below its opening, then
    hold there in position mode."""
    hole = cell.scene.target_hole
    above = cell.hole_tool_pose(hole, height=0.02)
    move_to(robot, above, settle=0.1)
    robot.set_mode(RobotMode.STIFFNESS, STIFFNESS)
    below = cell.hole_tool_pose(hole, height=-0.015)
    for pose in straight_line(above, below, 0.01, robot.period):
        robot.command(pose)
    for _ in range(100):
        robot.command(below)
    robot.set_mode(RobotMode.POSITION)


def retract(cell: SimCell, robot: SimRobot, distance: float) -> None:
    """Withdraw the tool `distance` [m] along the hole's axis and let it settle."""
    hole = cell.scene.hole_poses()[cell.scene.target_hole]
    tool = robot.state().tool
    away = tool.position + distance * quat_rotate(hole.quaternion, [0.0, 0.0, 1.0])
    target = type(tool)(away, tool.quaternion)
    for pose in straight_line(tool, target, 0.05, robot.period):
        robot.command(pose)
    for _ in range(100):
        robot.command(target)


def bolt_in_hole(cell: SimCell):
    """The bolt's tip in the frame of the target hole (3,) [m]."""
    hole = cell.scene.hole_poses()[cell.scene.target_hole]
    return hole.inverse().transform(cell.bolt_pose().position)


@pytest.fixture
def cell():
    return SimCell.from_seed(0)


def test_the_held_bolt_follows_the_tool_and_the_sensor_reads_the_whole_tool(cell):
    with (
        SimRobot(cell) as robot,
        SimForceTorqueSensor(cell, np.random.default_rng(0), ForceTorqueModel.ideal()) as ft,
        SimGripper(robot) as gripper,
    ):
        assert gripper.holding
        move_to(robot, cell.hole_tool_pose(cell.scene.target_hole, height=0.05), settle=0.3)
        distance, angle = cell.tool_pose().distance(cell.bolt_pose())
        force = cell.sensor_to_base(ft.read().force)
    assert distance < 1e-7
    assert angle < 1e-7
    assert force == pytest.approx([0.0, 0.0, -cell.tool.mass * G], abs=1e-3)


def test_the_weld_keeps_the_bolt_in_the_fingers_under_insertion_loads(cell):
    """30 N along the bolt, 30 N across it and a 3 N·m twist about it, on the bolt's tip."""
    with SimRobot(cell) as robot, SimGripper(robot):
        axis = quat_rotate(cell.tool_pose().quaternion, [0.0, 0.0, 1.0])
        side = quat_rotate(cell.tool_pose().quaternion, [1.0, 0.0, 0.0])
        for force, torque in ((-30.0 * axis, 0.0 * axis), (30.0 * side, 3.0 * axis)):
            for _ in range(400):
                arm = cell.data.site_xpos[cell.bolt_tip_site] - cell.data.xipos[cell.bolt_body]
                cell.data.xfrc_applied[cell.bolt_body, :3] = force
                cell.data.xfrc_applied[cell.bolt_body, 3:] = torque + cross(arm, force)
                cell.step()
            offset = cell.tool_pose().inverse().transform(cell.bolt_pose().position)
            assert np.linalg.norm(offset) < 1e-6
        cell.data.xfrc_applied[cell.bolt_body] = 0.0


def test_a_released_bolt_stays_in_the_hole_when_the_robot_retracts(cell):
    with SimRobot(cell) as robot, SimGripper(robot) as gripper:
        insert(cell, robot)
        inserted = bolt_in_hole(cell)
        gripper.release()
        assert not gripper.holding
        retract(cell, robot, 0.05)
        cell.advance(0.5)
        tip = bolt_in_hole(cell)
        gap = np.linalg.norm(cell.tool_pose().position - cell.bolt_pose().position)
    assert inserted[2] < -0.012
    # Seated on its collar (17 mm above the tip), on the hole's axis.
    assert tip[2] == pytest.approx(-cell.tool.collar_height, abs=2e-4)
    assert np.linalg.norm(tip[:2]) < 5e-4
    assert gap > 0.045
    assert np.abs(cell.data.qvel).max() < 1e-3


def test_gripping_again_takes_the_bolt_where_it_is(cell):
    with SimRobot(cell) as robot, SimGripper(robot) as gripper:
        insert(cell, robot)
        gripper.release()
        retract(cell, robot, 0.001)  # the bolt now seats on its collar, the TCP above it
        before = cell.bolt_pose()
        gripper.grip()
        assert gripper.holding
        jump = before.distance(cell.bolt_pose())
        offset = cell.tool_pose().inverse() @ cell.bolt_pose()
        retract(cell, robot, 0.03)
        carried = cell.tool_pose().inverse() @ cell.bolt_pose()
    assert jump[0] < 1e-6
    assert jump[1] < 1e-5
    assert np.linalg.norm(offset.position) > 1e-3  # not snapped back onto the TCP
    assert carried.distance(offset)[0] < 1e-5  # and carried out of the hole at that offset


def test_releasing_twice_is_fine_and_nothing_out_of_reach_is_gripped(cell):
    with SimRobot(cell) as robot, SimGripper(robot) as gripper:
        gripper.release()
        gripper.release()
        assert not gripper.holding
        cell.advance(0.3)  # the bolt falls away from the fingers
        with pytest.raises(DeviceError, match="nothing gripped"):
            gripper.grip()
        assert not gripper.holding


def test_before_connect_grip_and_release_are_refused(cell):
    gripper = SimGripper(SimRobot(cell))
    with pytest.raises(DeviceError, match="not connected"):
        gripper.grip()
    with pytest.raises(DeviceError, match="not connected"):
        gripper.release()
    assert gripper.holding  # as the cell starts
