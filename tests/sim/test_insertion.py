"""Peg in hole in the twin: a stiffness-controlled straight descent onto a ground-truth hole."""

import numpy as np
import pytest

from hrca.control.motion import move_to, straight_line
from hrca.devices import RobotMode
from hrca.geometry import Pose
from hrca.sim.cell import SimCell
from hrca.sim.robot import SimRobot

STIFFNESS = [500.0, 500.0, 800.0, 20.0, 20.0, 20.0]


def descend(seed: int, lateral: float, direction: float = 0.0):
    """Hover 20 mm over the target hole, `lateral` [m] off its axis in the hole plane along
    `direction` [rad], then descend in stiffness mode towards 15 mm below the opening.
    Returns the tip in the hole frame, and the cell."""
    cell = SimCell.from_seed(seed)
    hole = cell.scene.target_hole
    offset = Pose(lateral * np.array([np.cos(direction), np.sin(direction), 0.0]))
    with SimRobot(cell) as robot:
        above = cell.hole_tool_pose(hole, height=0.02) @ offset
        move_to(robot, above, settle=0.1)
        robot.set_mode(RobotMode.STIFFNESS, STIFFNESS)
        below = cell.hole_tool_pose(hole, height=-0.015) @ offset
        for pose in straight_line(above, below, 0.01, robot.period):
            state = robot.command(pose)
            assert np.all(np.isfinite(state.joints))
        for _ in range(200):
            state = robot.command(below)
    T_base_hole = cell.scene.hole_poses()[hole]
    return T_base_hole.inverse().transform(state.tool.position), cell


@pytest.mark.parametrize(
    ("seed", "lateral", "direction"), [(0, 0.0, 0.0), (1, 0.001, 0.7), (2, 0.001, 2.5)]
)
def test_descent_inserts_the_bolt_with_up_to_one_millimetre_of_error(seed, lateral, direction):
    tip, _ = descend(seed, lateral, direction)
    assert tip[2] < -0.012  # through the 10 mm bar, towards the 15 mm goal
    assert np.linalg.norm(tip[:2]) < 0.0005  # centred by the hole wall


@pytest.mark.parametrize(("seed", "direction"), [(3, 0.0), (4, 1.9)])
def test_three_millimetres_off_it_stops_on_the_rim(seed, direction):
    tip, cell = descend(seed, 0.003, direction)
    assert tip[2] == pytest.approx(0.0, abs=5e-4)  # resting on the top face, not through it
    assert np.linalg.norm(tip[:2]) == pytest.approx(0.003, abs=5e-4)
    assert np.all(np.isfinite(cell.data.qacc))
    assert np.abs(cell.data.qvel).max() < 0.05  # at rest, no solver blow-up
