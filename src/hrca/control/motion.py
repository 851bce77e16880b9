"""Straight-line tool motions: poses every control period from one pose to another, and
moving a robot along them."""

from __future__ import annotations

import numpy as np

from hrca.devices import Robot, RobotState
from hrca.geometry import Pose, quat_slerp
from hrca.profiles import smoothstep
from hrca.validation import positive_float


def straight_line(
    start: Pose, goal: Pose, speed: float, period: float, angular_speed: float = 1.0
) -> list[Pose]:
    """Poses every `period` [s] along the straight line from start to goal (slerp for the
    orientation), with a smooth 7th-order speed profile and a peak tool speed of about
    `speed` [m/s] (and a peak angular speed of at most `angular_speed` [rad/s]); at least one
    step. The last pose is the goal."""
    speed = positive_float("speed", speed)
    period = positive_float("period", period)
    angular_speed = positive_float("angular_speed", angular_speed)
    distance, angle = start.distance(goal)
    # Peak of the smoothstep profile is 35/16 × the mean speed.
    duration = max(distance / speed, angle / angular_speed) * 35.0 / 16.0
    n = max(1, int(np.ceil(duration / period)))
    s = smoothstep(np.arange(1, n + 1) / n)
    positions = start.position + s[:, None] * (goal.position - start.position)
    quaternions = quat_slerp(start.quaternion, goal.quaternion, s)
    return [Pose(p, q) for p, q in zip(positions, quaternions, strict=True)]


def move_to(
    robot: Robot,
    goal: Pose,
    speed: float = 0.25,
    settle: float = 0.3,
    angular_speed: float = 1.0,
) -> RobotState:
    """Command `robot` along `straight_line` to `goal` at about `speed` [m/s] (turning at
    about `angular_speed` [rad/s]), then hold the goal for `settle` [s] (whole control
    cycles); returns the last state."""
    state = robot.state()
    for pose in straight_line(state.tool, goal, speed, robot.period, angular_speed):
        state = robot.command(pose)
    for _ in range(round(settle / robot.period)):
        state = robot.command(goal)
    return state
