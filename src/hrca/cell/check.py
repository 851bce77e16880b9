"""A check of a real cell: connect to each configured device in turn, take a few
measurements, close it again, and report what works. Nothing moves: the robot is only told
to hold where it is. Printing is the CLI's job: what the drivers log while a device is
checked goes into that device's report.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import numpy as np

from hrca.cell.config import CellConfig
from hrca.devices import Clock, Device
from hrca.devices.config import ROLES
from hrca.errors import HrcaError
from hrca.hardware.clock import WallClock


@dataclass(frozen=True)
class DeviceReport:
    """How one device fared: its name, whether it works (or is not configured), a one-line
    message, and figures (name → value, units in the name)."""

    name: str
    ok: bool
    message: str
    figures: dict[str, float] = field(default_factory=dict)


def _figures(device: Device) -> dict[str, float]:
    """A device's link figures (the numbers of its `statistics()`, where it has one)."""
    statistics = getattr(device, "statistics", None)
    if statistics is None:
        return {}
    return {k: float(v) for k, v in vars(statistics()).items() if isinstance(v, int | float)}


def check_robot(robot, cycles: int = 200) -> tuple[bool, str, dict[str, float]]:
    """Hold the measured pose for `cycles` cycles (nothing moves)."""
    for _ in range(cycles):
        state = robot.hold()
    x, y, z = 1e3 * state.tool.position
    figures = {"x_mm": x, "y_mm": y, "z_mm": z} | _figures(robot)
    answered = ""
    if "cycles" in figures:
        answered = f"; {figures['answered']:.0f}/{figures['cycles']:.0f} cycles answered"
    return True, f"tool at ({x:.1f}, {y:.1f}, {z:.1f}) mm{answered}", figures


def check_sensor(sensor, clock: Clock, duration: float = 0.5) -> tuple[bool, str, dict]:
    """Stream the F/T sensor for `duration` [s] and read it."""
    start = _figures(sensor).get("samples", 0.0)
    time.sleep(duration)
    wrench = sensor.read()
    figures = _figures(sensor)
    age = clock.now() - wrench.time
    rate = (figures.get("samples", 0.0) - start) / duration
    force = float(np.linalg.norm(wrench.force))
    message = f"{rate:.0f} samples/s, |force| {force:.2f} N"
    if wrench.saturated:
        message += ", SATURATED or status set"
    figures |= {
        "rate_hz": rate,
        "force_n": force,
        "torque_nm": float(np.linalg.norm(wrench.torque)),
        "age_s": age,
    }
    return not wrench.saturated, message, figures


def check_camera(camera) -> tuple[bool, str, dict[str, float]]:
    """Capture one frame."""
    frame = camera.capture()
    valid = float(np.mean(frame.depth > 0))
    k = frame.intrinsics
    message = f"{k.width}×{k.height}, fx {k.fx:.1f} px, {100 * valid:.0f} % valid depth"
    return True, message, {"fx_px": k.fx, "fy_px": k.fy, "valid_depth": valid}


def check_gripper(gripper) -> tuple[bool, str, dict[str, float]]:
    """Read whether the gripper is closed (it is not moved)."""
    return True, "closed" if gripper.holding else "not closed", {}


def _check(role: str, config: CellConfig, clock: Clock) -> DeviceReport:
    """Connect the device of `role` (and the robot a gripper is driven through), check it,
    close it."""
    device_config = config.device(role)
    if device_config is None:
        return DeviceReport(role, True, "not configured")
    built: dict[str, Device] = {}
    with contextlib.ExitStack() as stack:
        if role == "gripper":
            robot_config = config.devices["robot"]
            built["robot"] = stack.enter_context(robot_config.build(clock, built))
        device = stack.enter_context(device_config.build(clock, built))
        if role == "robot":
            ok, message, figures = check_robot(device)
        elif role == "force_torque":
            ok, message, figures = check_sensor(device, clock)
        elif role == "camera":
            ok, message, figures = check_camera(device)
        elif role == "gripper":
            ok, message, figures = check_gripper(device)
        else:
            ok, message, figures = True, "opened", {}
    return DeviceReport(role, ok, f"{device_config.describe()}: {message}", figures)


def check_cell(config: CellConfig, clock: Clock | None = None) -> list[DeviceReport]:
    """Check every role's device in turn (`hrca.devices.config.ROLES`); a device that fails
    gets a report with its error, and the others are still checked."""
    clock = clock or WallClock()
    reports = []
    for role in ROLES:
        with _logged() as logged:
            try:
                report = _check(role, config, clock)
            except HrcaError as error:
                report = DeviceReport(role, False, str(error))
        news = [message for message in logged if message not in report.message]
        reports.append(replace(report, message="; ".join([report.message, *news])))
    return reports


class _Collector(logging.Handler):
    """Keeps the distinct messages of the records it handles."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        message = record.getMessage()
        if message not in self.messages:
            self.messages.append(message)


@contextlib.contextmanager
def _logged() -> Iterator[list[str]]:
    """The warnings and errors hrca's loggers emit while the block runs (drivers' receive
    threads included), kept from the handlers they would reach otherwise."""
    logger = logging.getLogger("hrca")
    collector, propagate = _Collector(), logger.propagate
    logger.addHandler(collector)
    logger.propagate = False
    try:
        yield collector.messages
    finally:
        logger.removeHandler(collector)
        logger.propagate = propagate
