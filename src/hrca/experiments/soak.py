"""A soak of the real-cell path: the control loop at the controller's period against the
robot and F/T sensor of a cell file (the protocol twin, `hrca twin-server`, or a real cell
with the arm free to move a few millimetres), the F/T streaming and every cycle recorded, for
minutes. It reports the send intervals (p50, p99, max), missed cycles and replies lost, late,
duplicated, reordered or malformed (the link's own figures), the F/T stream's figures, the
process's memory at the start and the end, and whether the recording reads back whole.

The tool moves on a circle of `radius` in the horizontal plane about where it starts, once
every `lap` seconds (2.4 mm/s at the defaults: far below every limit).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hrca.cell.config import CellConfig
from hrca.cell.devices import build_devices
from hrca.errors import HrcaError
from hrca.geometry import Pose
from hrca.jsonfile import write_json
from hrca.recording import DemonstrationWriter, read_demonstration

FORMAT = "hrca.experiment.soak"


def resident_memory() -> int:
    """The process's resident memory now [bytes] (Linux: /proc/self/statm)."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE")


def soak(
    config: CellConfig,
    duration: float,
    out: Path,
    radius: float = 0.002,
    lap: float = 5.0,
    progress: Callable[[float], None] | None = None,
) -> dict[str, Any]:
    """Run the loop for `duration` [s] on `config`'s robot and sensor, record to
    OUT/soak.h5, and write OUT/results.json (format `FORMAT`); returns its document.

    Raises
    ------
    HrcaError
        If a device fails (the loop stops, the robot holds, and the error says so).
    """
    devices = build_devices(config)
    devices = replace(devices, camera=None, pedal=None, gripper=None)
    out.mkdir(parents=True, exist_ok=True)
    memory = [resident_memory()]
    recorded = cycles = 0
    error: str | None = None
    with devices:
        robot, sensor = devices.robot, devices.sensor
        start = robot.state()
        writer = DemonstrationWriter(
            out / "soak.h5",
            robot=config.device("robot").describe(),
            controller="scripted",
            gains={},
            T_tool_sensor=sensor.T_tool_sensor,
            sensor_frame="sensor",
            overwrite=True,
        )
        began = time.monotonic()
        last_time, next_report = -math.inf, began + 10.0
        with writer:
            try:
                while (now := time.monotonic()) - began < duration:
                    angle = 2.0 * math.pi * (now - began) / lap
                    offset = radius * np.array([math.cos(angle) - 1.0, math.sin(angle), 0.0])
                    command = Pose(start.tool.position + offset, start.tool.quaternion)
                    state = robot.command(command)
                    wrench = sensor.read()
                    cycles += 1
                    if state.time > last_time:  # a lost reply repeats the state
                        writer.append(
                            state.time,
                            state.tool,
                            state.joints,
                            wrench.as_array(),
                            np.zeros(6),
                            command,
                        )
                        recorded += 1
                        last_time = state.time
                    if now >= next_report:
                        memory.append(resident_memory())
                        next_report += 10.0
                        if progress is not None:
                            progress(now - began)
            except HrcaError as failure:
                robot.hold()
                error = str(failure)
        link = robot.statistics() if hasattr(robot, "statistics") else None
        stream = sensor.statistics() if hasattr(sensor, "statistics") else None
    memory.append(resident_memory())
    back = read_demonstration(out / "soak.h5")
    times = back.times
    document = {
        "format": FORMAT,
        "version": 1,
        "duration_s": duration,
        "period_s": robot.period,
        "cycles": cycles,
        "recorded": recorded,
        "error": error,
        "link": None if link is None else _figures(link),
        "ft_stream": None if stream is None else _figures(stream),
        "memory_bytes": memory,
        "memory_growth_bytes": memory[-1] - memory[1] if len(memory) > 2 else 0,
        "file": {
            "samples": len(back),
            "complete": back.complete,
            "times_increasing": bool(np.all(np.diff(times) > 0)),
            "whole": len(back) == recorded and back.complete,
        },
    }
    write_json(out / "results.json", document)
    return document


def _figures(statistics) -> dict[str, Any]:
    """A statistics dataclass as JSON numbers (NaN as null)."""
    figures = {}
    for name, value in vars(statistics).items():
        if isinstance(value, float) and not math.isfinite(value):
            value = None
        figures[name] = value
    return figures
