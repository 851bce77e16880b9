"""The twin's devices as a cell, and what only the twin can do with them (a tool-load
calibration against its ground truth)."""

from __future__ import annotations

import numpy as np

from hrca.cell.devices import CellDevices
from hrca.control.admittance import ToolLoad
from hrca.control.motion import move_to
from hrca.control.tool_calibration import CALIBRATION_TILTS, fit_tool_load, tilted_poses
from hrca.geometry import Pose
from hrca.randomness import Stream, stream
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell, SimClock
from hrca.sim.ft_sensor import SimForceTorqueSensor
from hrca.sim.gripper import SimGripper
from hrca.sim.pedal import SimStepSignal
from hrca.sim.robot import SimRobot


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
    """Hold the tool still in a few orientations (`CALIBRATION_TILTS`, `tilted_poses`), read
    the sensor with the sensor's orientation from the twin's ground truth, and estimate the
    tool's load (`fit_tool_load`); returns to the start pose. (The cell's own calibration,
    through the device interfaces only, is `hrca.control.tool_calibration`'s.)"""
    cell = robot.cell
    start = robot.state().tool
    orientations, wrenches = [], []
    for goal in tilted_poses(start, CALIBRATION_TILTS):
        move_to(robot, goal, speed=0.2, settle=60 * robot.period)
        cell.advance(0.05)
        readings = []
        for _ in range(50):
            cell.step()
            readings.append(sensor.read().as_array())
        orientations.append(cell.T_base_sensor().quaternion)
        wrenches.append(np.mean(readings, axis=0))
    move_to(robot, start, speed=0.2, settle=60 * robot.period)
    return fit_tool_load(np.array(orientations), np.array(wrenches)).load
