"""A check of a real cell: connect to each configured device in turn, take a few
measurements, close it again, and report what works. Nothing moves: the robot is only told
to hold where it is. Printing is the CLI's job: what the drivers log while a device is
checked goes into that device's report.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace

import numpy as np

from hrca.devices import Clock
from hrca.errors import HrcaError
from hrca.hardware.cell_config import (
    CellConfig,
    build_camera,
    build_gripper,
    build_pedal,
    build_robot,
    build_sensor,
)
from hrca.hardware.clock import WallClock
from hrca.hardware.melfa import quaternion_to_abc


@dataclass(frozen=True)
class DeviceReport:
    """How one device fared: its name, whether it works (or is not configured), a one-line
    message, and figures (name → value, units in the name)."""

    name: str
    ok: bool
    message: str
    figures: dict[str, float] = field(default_factory=dict)


def check_robot(config: CellConfig, clock: Clock, cycles: int = 200) -> DeviceReport:
    """Open the Mxt link and hold the measured pose for `cycles` cycles."""
    with build_robot(config, clock) as robot:
        for _ in range(cycles):
            state = robot.hold()
        figures = robot.statistics()
    x, y, z = 1e3 * state.tool.position
    a, b, c = np.degrees(quaternion_to_abc(state.tool.quaternion))
    return DeviceReport(
        "robot",
        True,
        f"MELFA {config.robot.controller.value} at {config.robot.host}: tool at "
        f"({x:.1f}, {y:.1f}, {z:.1f}) mm, ABC ({a:.1f}, {b:.1f}, {c:.1f})°; "
        f"{figures.answered}/{figures.cycles} cycles answered",
        {
            "x_mm": x,
            "y_mm": y,
            "z_mm": z,
            "cycle_p50_ms": 1e3 * figures.cycle_p50,
            "cycle_p99_ms": 1e3 * figures.cycle_p99,
            "lost": figures.lost,
            "missed_cycles": figures.missed_cycles,
            "malformed": figures.malformed,
        },
    )


def check_sensor(config: CellConfig, clock: Clock, duration: float = 0.5) -> DeviceReport:
    """Stream the F/T sensor for `duration` [s] and read it."""
    with build_sensor(config, clock) as sensor:
        start = sensor.statistics().samples
        time.sleep(duration)
        wrench = sensor.read()
        figures = sensor.statistics()
        age = clock.now() - wrench.time
    rate = (figures.samples - start) / duration
    force = float(np.linalg.norm(wrench.force))
    return DeviceReport(
        "force_torque",
        not wrench.saturated,
        f"{config.force_torque.kind} at {config.force_torque.host}: {rate:.0f} samples/s, "
        f"|force| {force:.2f} N" + (", SATURATED or status set" if wrench.saturated else ""),
        {
            "rate_hz": rate,
            "force_n": force,
            "torque_nm": float(np.linalg.norm(wrench.torque)),
            "age_s": age,
            "dropped": figures.dropped,
            "malformed": figures.malformed,
            "status": figures.status,
        },
    )


def check_camera(config: CellConfig, clock: Clock) -> DeviceReport:
    """Capture one frame."""
    camera = build_camera(config, clock)
    if camera is None:
        return DeviceReport("camera", True, "not configured")
    with camera:
        frame = camera.capture()
    valid = float(np.mean(frame.depth > 0))
    k = frame.intrinsics
    return DeviceReport(
        "camera",
        True,
        f"RealSense {config.camera.serial or config.camera.recording}: {k.width}×{k.height}, "
        f"fx {k.fx:.1f} px, {100 * valid:.0f} % valid depth",
        {"fx_px": k.fx, "fy_px": k.fy, "valid_depth": valid, "depth_scale": camera.depth_scale},
    )


def check_pedal(config: CellConfig, clock: Clock) -> DeviceReport:
    """Open the pedal's input device (pressing it is not awaited)."""
    pedal = build_pedal(config, clock)
    if pedal is None:
        return DeviceReport("pedal", True, "not configured")
    with pedal:
        pass
    return DeviceReport("pedal", True, f"{config.pedal.device} opened, key {config.pedal.key}")


def check_gripper(config: CellConfig, clock: Clock) -> DeviceReport:
    """Read the hand's check inputs over the Mxt link (the hand is not moved)."""
    if config.gripper is None:
        return DeviceReport("gripper", True, "not configured")
    with build_robot(config, clock) as robot:
        gripper = build_gripper(config, robot)
        assert gripper is not None
        with gripper:
            holding = gripper.holding
    state = "closed" if holding else "not closed"
    return DeviceReport("gripper", True, f"hand check inputs {config.gripper.inputs} read: {state}")


def check_cell(config: CellConfig, clock: Clock | None = None) -> list[DeviceReport]:
    """Check the robot, the F/T sensor, the camera, the pedal and the gripper in turn; a
    device that fails gets a report with its error, and the others are still checked."""
    clock = clock or WallClock()
    checks: list[tuple[str, Callable[[CellConfig, Clock], DeviceReport]]] = [
        ("robot", check_robot),
        ("force_torque", check_sensor),
        ("camera", check_camera),
        ("pedal", check_pedal),
        ("gripper", check_gripper),
    ]
    reports = []
    for name, check in checks:
        with _logged() as logged:
            try:
                report = check(config, clock)
            except HrcaError as error:
                report = DeviceReport(name, False, str(error))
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
