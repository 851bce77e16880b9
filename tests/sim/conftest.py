"""A cell with its robot, shared by the simulation tests."""

import pytest

from hrca.control.motion import straight_line
from hrca.sim.cell import SimCell
from hrca.sim.robot import SimRobot


def move(robot: SimRobot, goal, speed: float = 0.25, settle: float = 0.3):
    """Command a straight line to `goal`, then hold it for `settle` [s]; returns the state."""
    for pose in straight_line(robot.state().tool, goal, speed, robot.period):
        robot.command(pose)
    state = None
    for _ in range(int(settle / robot.period)):
        state = robot.command(goal)
    return state


@pytest.fixture
def cell() -> SimCell:
    return SimCell.from_seed(0)


@pytest.fixture
def robot(cell):
    with SimRobot(cell) as robot:
        yield robot
