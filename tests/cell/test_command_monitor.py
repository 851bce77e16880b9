"""The command monitor counts what breaks a limit and never changes a command."""

import numpy as np
import pytest

from hrca.cell.command_monitor import CommandLimits, MonitoredRobot
from hrca.devices import RobotState
from hrca.geometry import Pose


class Robot:
    period = 0.004

    def __init__(self):
        self.time, self.sent = 0.0, []
        self.tool = Pose([0.5, 0.0, 0.3])

    def state(self):
        return RobotState(self.time, self.tool, np.zeros(6), np.zeros(6))

    def command(self, pose):
        self.sent.append(pose)
        self.time += self.period
        self.tool = pose
        return self.state()

    def hold(self):
        return self.state()


def test_commands_over_a_limit_are_counted_and_passed_on():
    robot = Robot()
    monitor = MonitoredRobot(robot, CommandLimits(speed=0.25, step=0.001))
    for k in range(1, 51):  # 0.5 mm a cycle: 125 mm/s
        monitor.command(Pose([0.5 + 5e-4 * k, 0.0, 0.3]))
    assert monitor.unsafe_commands == 0
    assert monitor.max_step_m == pytest.approx(5e-4)
    assert monitor.max_tool_speed_mps == pytest.approx(0.125, rel=1e-6)
    monitor.command(Pose([0.5 + 5e-4 * 50 + 0.0012, 0.0, 0.3]))  # a 1.2 mm step: both limits
    monitor.command(Pose([0.5 + 5e-4 * 50 + 0.0012, 0.0, 5.0]))  # out of the workspace too
    assert monitor.unsafe_commands == 2
    assert len(robot.sent) == 52  # nothing withheld
    assert not monitor.holding
    monitor.hold()
    assert monitor.holding
