"""Straight-line tool motions."""

import numpy as np
import pytest

from hrca.control.motion import straight_line
from hrca.geometry import Pose, quat_angle, quat_exp


def test_line_ends_at_the_goal_and_keeps_to_the_speed():
    start = Pose([0.4, 0.0, 0.3])
    goal = Pose([0.5, 0.1, 0.2], quat_exp([0.0, 0.0, 0.2]))
    poses = straight_line(start, goal, speed=0.1, period=0.004)
    assert poses[-1].distance(goal) == pytest.approx((0.0, 0.0), abs=1e-12)
    positions = np.array([p.position for p in poses])
    speeds = np.linalg.norm(np.diff(positions, axis=0), axis=1) / 0.004
    assert speeds.max() <= 0.1 * 1.01
    # On the line: every point is start + s · (goal − start).
    direction = (goal.position - start.position) / np.linalg.norm(goal.position - start.position)
    offsets = positions - start.position
    assert np.abs(offsets - np.outer(offsets @ direction, direction)).max() < 1e-12
    turns = quat_angle(np.array([p.quaternion for p in poses]), start.quaternion)
    assert np.all(np.diff(turns) >= -1e-12)


def test_a_line_to_where_it_is_has_one_step():
    pose = Pose([0.4, 0.0, 0.3])
    assert len(straight_line(pose, pose, 0.1, 0.004)) == 1


def test_a_turn_keeps_to_its_angular_speed():
    start = Pose([0.4, 0.0, 0.3])
    goal = Pose([0.4, 0.0, 0.3], quat_exp([0.0, 0.0, 0.5]))
    poses = straight_line(start, goal, speed=0.1, period=0.004, angular_speed=0.25)
    turns = quat_angle(
        np.array([p.quaternion for p in poses[1:]]), [p.quaternion for p in poses[:-1]]
    )
    assert turns.max() / 0.004 <= 0.25 * 1.01
    assert turns.max() / 0.004 > 0.25 * 0.95
