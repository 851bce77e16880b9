"""Measuring the tool's load on a robot: a few static poses near the current one (the tool
turned about its own point), the wrench averaged at each once the arm has settled, and the
fit of `hrca.control.gravity.estimate_tool_load` with its residual. The same pose choice
serves the twin (`hrca.cell.twin.devices.calibrate_tool_load`) and the real cell
(``hrca calibrate tool``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.control.admittance import GRAVITY, SafetyLimits, ToolLoad
from hrca.control.gravity import estimate_tool_load
from hrca.control.motion import move_to
from hrca.devices import ForceTorqueSensor, Robot
from hrca.errors import HrcaError, InvalidInputError
from hrca.geometry import Pose, quat_exp, quat_multiply, quat_to_matrix
from hrca.validation import finite_array, positive_float, positive_int

#: Tilts of the tool (rotation vectors [rad], base frame) the twin calibrates with.
CALIBRATION_TILTS = ((0.0, 0.0, 0.0), (0.6, 0.0, 0.0), (0.0, 0.6, 0.0), (-0.5, 0.0, 0.4))


def calibration_tilts(n: int, angle: float) -> NDArray:
    """`n` ≥ 3 tilts (n, 3) (rotation vectors [rad], base frame): none first, then turns by
    `angle` [rad] about horizontal axes spread evenly in azimuth (two axes at right angles
    for n = 3), so that gravity points differently in the sensor frame at each."""
    n = positive_int("n", n)
    if n < 3:
        raise InvalidInputError(f"the tool-load calibration needs ≥ 3 poses, got {n}")
    angle = positive_float("angle", angle)
    if n == 3:
        azimuths = np.array([0.0, 0.5 * np.pi])
    else:
        azimuths = np.linspace(0.0, 2.0 * np.pi, n - 1, endpoint=False)
    axes = np.stack((np.cos(azimuths), np.sin(azimuths), np.zeros(n - 1)), axis=1)
    return np.vstack((np.zeros(3), angle * axes))


def tilted_poses(start: Pose, tilts: ArrayLike) -> list[Pose]:
    """`start` turned by each tilt (K, 3) (rotation vectors [rad], base frame) about the tool
    point: the position stays, only the orientation changes."""
    tilts = finite_array("tilts", tilts, (None, 3))
    return [
        Pose(start.position, quat_multiply(quat_exp(0.5 * tilt), start.quaternion))
        for tilt in tilts
    ]


@dataclass(frozen=True)
class ToolLoadFit:
    """A tool-load fit: the load, the sensor bias (6,) [N, N·m] found with it, and the rms
    residual of the K readings' forces [N] and torques [N·m] against the fitted model."""

    load: ToolLoad
    bias: NDArray
    rms_force: float
    rms_torque: float


def fit_tool_load(q_base_sensor: ArrayLike, wrenches: ArrayLike) -> ToolLoadFit:
    """`estimate_tool_load` on K ≥ 3 static readings (orientations (K, 4) w, x, y, z, base
    frame; wrenches (K, 6) [N, N·m], sensor frame), with the residual of the fit.

    Raises
    ------
    InvalidInputError
        As `estimate_tool_load`.
    """
    load, bias = estimate_tool_load(q_base_sensor, wrenches)
    quaternions = finite_array("q_base_sensor", q_base_sensor, (None, 4))
    wrenches = finite_array("wrenches", wrenches, (quaternions.shape[0], 6))
    weight = load.mass * np.einsum("kji,j->ki", quat_to_matrix(quaternions), GRAVITY)
    force = weight + bias[:3]
    torque = np.cross(load.centre_of_mass, weight) + bias[3:]
    rms_force = float(np.sqrt(np.mean(np.sum((wrenches[:, :3] - force) ** 2, axis=1))))
    rms_torque = float(np.sqrt(np.mean(np.sum((wrenches[:, 3:] - torque) ** 2, axis=1))))
    return ToolLoadFit(load, bias, rms_force, rms_torque)


@dataclass(frozen=True)
class StaticReadings:
    """What the sensor read at rest at K poses: the measured tool poses (T_base_tool), the
    sensor's orientations (K, 4) (w, x, y, z, base frame) and the mean wrenches (K, 6)
    [N, N·m], sensor frame."""

    T_base_tool: list[Pose]
    q_base_sensor: NDArray
    wrenches: NDArray


def read_at_rest(robot: Robot, sensor: ForceTorqueSensor, hold: Pose, samples: int) -> NDArray:
    """The mean wrench (6,) [N, N·m] over `samples` control cycles spent commanding `hold`.

    Raises
    ------
    HrcaError
        If a reading is saturated or not finite.
    """
    readings = []
    for _ in range(positive_int("samples", samples)):
        robot.command(hold)
        wrench = sensor.read()
        if wrench.broken:
            raise HrcaError("the F/T sensor reads saturated or not finite values at rest")
        readings.append(wrench.as_array())
    return np.mean(readings, axis=0)


def measure_static_poses(
    robot: Robot,
    sensor: ForceTorqueSensor,
    poses: Sequence[Pose],
    limits: SafetyLimits | None = None,
    speed: float = 0.05,
    angular_speed: float = 0.3,
    settle: float = 1.0,
    samples: int = 200,
) -> StaticReadings:
    """Move `robot` along straight lines (`move_to`) to each pose in turn, at about `speed`
    [m/s] and `angular_speed` [rad/s] (at most `limits`' caps over the profile's peak),
    hold it `settle` [s], and average the wrench over `samples` cycles there; then go back
    to where it started. The sensor's orientation is the measured tool pose's with the
    sensor's frame in the tool (`ForceTorqueSensor.T_tool_sensor`).

    Raises
    ------
    InvalidInputError
        If a pose lies outside `limits`' workspace (nothing moved).
    HrcaError
        If a reading at rest is broken; UnreachablePoseError if the robot refuses a step
        (it then holds where it is).
    """
    limits = limits or SafetyLimits()
    low, high = (np.array(corner) for corner in limits.workspace)
    for k, pose in enumerate(poses):
        if np.any(pose.position < low) or np.any(pose.position > high):
            raise InvalidInputError(
                f"calibration pose {k} at {np.round(pose.position, 3).tolist()} m is outside "
                f"the workspace {limits.workspace} m: move the tool inside it first"
            )
    peak = 35.0 / 16.0  # the straight line's peak over its mean speed
    speed = min(positive_float("speed", speed), limits.speed / peak)
    angular_speed = min(positive_float("angular_speed", angular_speed), limits.angular_speed / peak)
    start = robot.state().tool
    q_tool_sensor = sensor.T_tool_sensor.quaternion
    tools, orientations, wrenches = [], [], []
    try:
        for pose in poses:
            move_to(robot, pose, speed, settle, angular_speed)
            wrenches.append(read_at_rest(robot, sensor, pose, samples))
            state = robot.state()
            tools.append(state.tool)
            orientations.append(quat_multiply(state.tool.quaternion, q_tool_sensor))
        move_to(robot, start, speed, settle, angular_speed)
    except BaseException:
        robot.hold()
        raise
    return StaticReadings(tools, np.array(orientations), np.array(wrenches))
