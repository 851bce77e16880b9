"""The twin's devices as a cell, and what only the twin can do with them (a tool-load
calibration against its ground truth)."""

from __future__ import annotations

import numpy as np

from hrca.cell.devices import CellDevices
from hrca.control.admittance import ToolLoad
from hrca.control.gravity import estimate_tool_load
from hrca.control.motion import move_to
from hrca.geometry import Pose, quat_exp, quat_multiply
from hrca.randomness import Stream, stream
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell, SimClock
from hrca.sim.ft_sensor import SimForceTorqueSensor
from hrca.sim.gripper import SimGripper
from hrca.sim.pedal import SimStepSignal
from hrca.sim.robot import SimRobot

#: Tilts of the tool (rotation vectors [rad], base frame) for the tool-load calibration.
CALIBRATION_TILTS = ((0.0, 0.0, 0.0), (0.6, 0.0, 0.0), (0.0, 0.6, 0.0), (-0.5, 0.0, 0.4))


def twin_devices(
    cell: SimCell, noise_seed: int, camera: bool = True, calibration_error: Pose | None = None
) -> CellDevices:
    """The devices of `cell` (not connected): robot, F/T sensor, camera (where `camera`;
    its extrinsic calibration off by `calibration_error`, see `SimRGBDCamera`), pedal and
    gripper on simulated time; the sensor's and the camera's noise from their own streams of
    `noise_seed` (`hrca.randomness`)."""
    robot = SimRobot(cell)
    noise = stream(noise_seed, Stream.CAMERA_NOISE)
    return CellDevices(
        SimClock(cell),
        robot,
        SimForceTorqueSensor(cell, stream(noise_seed, Stream.FT_NOISE)),
        SimRGBDCamera(cell, noise, calibration_error=calibration_error) if camera else None,
        SimStepSignal(cell),
        SimGripper(robot),
    )


def calibrate_tool_load(robot: SimRobot, sensor: SimForceTorqueSensor) -> ToolLoad:
    """Hold the tool still in a few orientations (`CALIBRATION_TILTS`), read the sensor, and
    estimate the tool's load (`estimate_tool_load`); returns to the start pose."""
    cell = robot.cell
    start = robot.state().tool
    orientations, wrenches = [], []
    for tilt in CALIBRATION_TILTS:
        goal = Pose(start.position, quat_multiply(quat_exp(0.5 * np.array(tilt)), start.quaternion))
        move_to(robot, goal, speed=0.2, settle=60 * robot.period)
        cell.advance(0.05)
        readings = []
        for _ in range(50):
            cell.step()
            readings.append(sensor.read().as_array())
        orientations.append(cell.T_base_sensor().quaternion)
        wrenches.append(np.mean(readings, axis=0))
    move_to(robot, start, speed=0.2, settle=60 * robot.period)
    load, _ = estimate_tool_load(np.array(orientations), np.array(wrenches))
    return load
