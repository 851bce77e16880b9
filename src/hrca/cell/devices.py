"""The devices of one cell, real or twin, on one clock: what the sessions run on."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Self

from hrca.cell.config import CellConfig
from hrca.control.admittance import AdmittanceController, KTCGains, SafetyLimits, ToolLoad
from hrca.devices import (
    Clock,
    Device,
    ForceTorqueSensor,
    Gripper,
    RGBDCamera,
    Robot,
    StepSignal,
)
from hrca.devices.config import ROLES
from hrca.hardware.clock import WallClock


@dataclass
class CellDevices:
    """A cell's devices, sharing one clock.

    Parameters
    ----------
    clock : Clock
        Simulated seconds in the twin, monotonic wall time on the real cell.
    robot : Robot
    sensor : ForceTorqueSensor
        The wrist F/T sensor.
    camera, pedal, gripper : RGBDCamera, StepSignal, Gripper, optional
        None where the cell has none.

    As a context manager it connects them in the order of `hrca.devices.config.ROLES` (the
    gripper after the robot it may be driven through) and closes them in reverse, also when
    connecting one fails.
    """

    clock: Clock
    robot: Robot
    sensor: ForceTorqueSensor
    camera: RGBDCamera | None = None
    pedal: StepSignal | None = None
    gripper: Gripper | None = None
    _stack: contextlib.ExitStack | None = field(default=None, repr=False)

    def in_order(self) -> list[Device]:
        """The configured devices, in the order they connect."""
        devices = (self.robot, self.sensor, self.camera, self.pedal, self.gripper)
        return [device for device in devices if device is not None]

    def __enter__(self) -> Self:
        with contextlib.ExitStack() as stack:
            for device in self.in_order():
                stack.enter_context(device)
            self._stack = stack.pop_all()
        return self

    def __exit__(self, *exc_info: object) -> None:
        stack, self._stack = self._stack, None
        if stack is not None:
            stack.close()


#: What stands between a session and a cell's connected devices (a STOP latch on the robot,
#: a shared pedal, a command monitor, injected faults): the devices the session runs on.
Wrap = Callable[["CellDevices"], "CellDevices"]


def build_devices(
    config: CellConfig, clock: Clock | None = None, only_arm: bool = False
) -> CellDevices:
    """The devices of the cell file, on one clock (wall clock by default), not connected;
    with `only_arm` just the robot and the F/T sensor.

    Raises
    ------
    DeviceError
        If a device cannot be made (e.g. the pedal's input device does not open).
    """
    clock = clock or WallClock()
    built: dict[str, Device] = {}
    for role in ("robot", "force_torque") if only_arm else ROLES:
        device_config = config.device(role)
        if device_config is not None:
            built[role] = device_config.build(clock, built)
    return CellDevices(
        clock,
        built["robot"],
        built["force_torque"],
        built.get("camera"),
        built.get("pedal"),
        built.get("gripper"),
    )


def build_controller(
    devices: CellDevices,
    gains: KTCGains | None = None,
    limits: SafetyLimits | None = None,
    tool: ToolLoad | None = None,
) -> AdmittanceController:
    """The KTC for the cell's robot (its period) and sensor (its frame in the tool)."""
    return AdmittanceController(
        gains or KTCGains(),
        limits or SafetyLimits(),
        devices.robot.period,
        devices.sensor.T_tool_sensor,
        tool,
    )
