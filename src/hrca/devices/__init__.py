"""The devices of a cell as control code sees them: a robot, a wrist F/T sensor, an RGB-D
camera, a foot pedal, a gripper and a clock, with their data types. The MuJoCo twin
(`hrca.sim`) and the real drivers (`hrca.hardware`) implement them, so the same code runs on
both; neither package imports the other.

Frames and units: SI; poses are `Pose` objects ``T_base_tool`` (the tool centre point in the
robot base frame); wrenches are (force [N], torque [N·m]) in the sensor frame.
"""

from hrca.devices.camera import CameraIntrinsics, RGBDCamera, RGBDFrame
from hrca.devices.device import Clock, Device
from hrca.devices.force_torque import ForceTorqueSensor, Wrench, stale
from hrca.devices.gripper import Gripper
from hrca.devices.robot import Robot, RobotMode, RobotProxy, RobotState
from hrca.devices.step_signal import SinglePresses, StepEvent, StepSignal

__all__ = [
    "CameraIntrinsics",
    "Clock",
    "Device",
    "ForceTorqueSensor",
    "Gripper",
    "RGBDCamera",
    "RGBDFrame",
    "Robot",
    "RobotMode",
    "RobotProxy",
    "RobotState",
    "SinglePresses",
    "StepEvent",
    "StepSignal",
    "Wrench",
    "stale",
]
