"""A check of a real cell: connect to each configured device in turn, take a few
measurements, close it again, and report what works; then whether the cell's calibration
(`hrca.cell.calibration`) still fits it. Nothing moves: the robot is only told to hold where
it is. Printing is the CLI's job: what the drivers log while a device is checked goes into
that device's report.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import cast

import numpy as np

from hrca.cell.calibration import CellCalibration, CellFileStamp, calibration_path, cell_tool_id
from hrca.cell.config import CellConfig
from hrca.control.admittance import tool_weight
from hrca.devices import Clock, Device, ForceTorqueSensor, Robot
from hrca.devices.config import ROLES
from hrca.errors import HrcaError
from hrca.hardware.clock import WallClock

#: How far the wrench at rest, less the stored bias, may be from the stored tool's weight
#: before the check warns that the tool (or its load) changed: force [N], torque [N·m]
#: (a 0.2 kg part, or 0.95 kg shifted by 2 cm; well above the sensor's noise and a day's drift).
FORCE_TOLERANCE_N = 2.0
TORQUE_TOLERANCE_NM = 0.2
#: Readings averaged at rest for that comparison, one per F/T sample.
REST_SAMPLES = 100


@dataclass(frozen=True)
class DeviceReport:
    """How one device (or the calibration) fared: its name, whether it works (or is not
    configured), a one-line message, figures (name → value, units in the name), and whether
    the message is a warning (it works, but something should be seen to: not a failure)."""

    name: str
    ok: bool
    message: str
    figures: dict[str, float] = field(default_factory=dict)
    warning: bool = False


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
    """Check every role's device in turn (`hrca.devices.config.ROLES`), then the calibration
    (`check_calibration`, measuring where the robot and the F/T sensor both work); a device
    that fails gets a report with its error, and the others are still checked."""
    clock = clock or WallClock()
    reports = []
    for role in [*ROLES, "calibration"]:
        with _logged() as logged:
            try:
                if role == "calibration":
                    working = {r.name for r in reports if r.ok}
                    measure = {"robot", "force_torque"} <= working
                    report = check_calibration(config, clock if measure else None)
                else:
                    report = _check(role, config, clock)
            except HrcaError as error:
                report = DeviceReport(role, False, str(error))
        news = [message for message in logged if message not in report.message]
        reports.append(replace(report, message="; ".join([report.message, *news])))
    return reports


def check_calibration(config: CellConfig, clock: Clock | None = None) -> DeviceReport:
    """Whether the calibration kept beside the cell file still fits the cell: it warns where
    there is none, where a part was found with another cell file (its sha256 differs), where
    the tool is not the one its load was measured for (`cell_tool_id`), and, with a `clock`
    (the robot and the F/T sensor reachable), where the wrench at rest now, less the stored
    bias, is off the stored tool's weight at the sensor's orientation now by more than
    `FORCE_TOLERANCE_N` or `TORQUE_TOLERANCE_NM` (the robot only holds).

    Raises
    ------
    HrcaError
        If the calibration file is bad, or a device fails while measuring.
    """
    name = "calibration"
    path = calibration_path(config.path)
    calibration = CellCalibration.for_cell(config.path)
    if calibration is None:
        return DeviceReport(
            name,
            True,
            f"no calibration file {path}: run `hrca calibrate tool --config {config.path}` "
            "(and `hrca calibrate camera`)",
            warning=True,
        )
    warnings: list[str] = []
    stamp = CellFileStamp.of(config.path)
    parts = {"tool": calibration.tool, "bias": calibration.bias, "camera": calibration.camera}
    for part, entry in parts.items():
        was = None if entry is None else entry.cell_file
        if was is not None and was.sha256 != stamp.sha256:
            warnings.append(
                f"{part} calibrated {entry.measured} with another cell file (it was "
                f"modified {was.modified}, is now {stamp.modified}): check it or calibrate again"
            )
    tool = calibration.tool
    figures: dict[str, float] = {}
    if tool is None:
        warnings.append("no tool load calibrated")
    else:
        tool_id, source = cell_tool_id(config)
        if tool.tool_id != tool_id:
            warnings.append(
                f"the tool changed since its load was calibrated {tool.measured} "
                f"({tool.tool_id!r} then, {tool_id!r} now, by {source}): calibrate again"
            )
        if clock is not None:
            figures = _rest_errors(config, clock, calibration)
            if (
                figures["force_error_n"] > FORCE_TOLERANCE_N
                or figures["torque_error_nm"] > TORQUE_TOLERANCE_NM
            ):
                warnings.append(
                    f"at rest the sensor reads {figures['force_error_n']:.2f} N and "
                    f"{figures['torque_error_nm']:.3f} N·m off the calibrated tool's weight "
                    f"(more than {FORCE_TOLERANCE_N:g} N or {TORQUE_TOLERANCE_NM:g} N·m): "
                    "the tool (or its load) changed; calibrate again"
                )
    if calibration.camera is None and config.device("camera") is not None:
        warnings.append("no camera calibration recorded")
    if warnings:
        return DeviceReport(name, True, f"{path}: " + "; ".join(warnings), figures, warning=True)
    dates = ", ".join(f"{part} {entry.measured}" for part, entry in parts.items() if entry)
    checked = ", weight at rest as calibrated" if figures else ""
    return DeviceReport(name, True, f"{path}: {dates}{checked}", figures)


def _rest_errors(
    config: CellConfig, clock: Clock, calibration: CellCalibration
) -> dict[str, float]:
    """Connect the robot and the F/T sensor, hold, and compare the mean wrench at rest, less
    the stored bias, with the stored tool's weight: the errors' norms [N], [N·m]."""
    tool, latest = calibration.tool, calibration.latest_bias()
    assert tool is not None
    assert latest is not None
    built: dict[str, Device] = {}
    with contextlib.ExitStack() as stack:
        for role in ("robot", "force_torque"):
            device = config.devices[role].build(clock, built)
            built[role] = stack.enter_context(device)
        robot = cast(Robot, built["robot"])
        sensor = cast(ForceTorqueSensor, built["force_torque"])
        readings, orientations = [], []
        for _ in range(REST_SAMPLES):
            state = robot.hold()
            wrench = sensor.read()
            if wrench.broken:
                raise HrcaError("the F/T sensor reads saturated or not finite values at rest")
            readings.append(wrench.as_array())
            orientations.append(state.tool.quaternion)
            clock.sleep(1.0 / sensor.rate)
        q_tool_sensor = sensor.T_tool_sensor.quaternion
    load = np.concatenate(([tool.mass], tool.centre_of_mass))
    weight = np.mean([tool_weight(load, q, q_tool_sensor) for q in orientations], axis=0)
    error = np.mean(readings, axis=0) - latest[0] - weight
    return {
        "force_error_n": float(np.linalg.norm(error[:3])),
        "torque_error_nm": float(np.linalg.norm(error[3:])),
    }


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
