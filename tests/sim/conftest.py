"""A cell with its robot, shared by the simulation tests."""

import pytest

from hrca.sim.cell import SimCell
from hrca.sim.robot import SimRobot


@pytest.fixture
def cell() -> SimCell:
    return SimCell.from_seed(0)


@pytest.fixture
def robot(cell):
    with SimRobot(cell) as robot:
        yield robot
