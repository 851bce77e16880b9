"""A 3.5 ms control loop recording a demonstration: cycle lateness without recording, with
the background writer thread, and with the synchronous block writes (`background=False`).

Each cycle waits for its deadline as a real-time loop does (sleep to 0.5 ms before it, then
spin), then does a cycle's work: it builds the measured and commanded poses and the joint and
wrench 6-vectors and, when recording, appends them. A cycle's time is from its deadline to
the end of its work (waking late counts); a cycle whose work ends after the next deadline
missed it. The three ways run in one process, taking turns in rounds of 1 s (`--seconds`
in all for each), so that other load on the machine falls on the three alike.

Run:  python benchmarks/recording_loop.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from hrca.geometry import Pose
from hrca.recording import DemonstrationWriter, read_demonstration

PERIOD = 0.0035  # the MELFA's real-time cycle [s]
SPIN = 0.0005  # the last part of the wait is spent spinning, not sleeping [s]


ROUND = 1.0  # the ways take turns this long [s]


def control_loop(seconds: float, writer: DemonstrationWriter | None, first: int = 0) -> np.ndarray:
    """Run the loop for `seconds`, from cycle `first` on; each cycle's time from its deadline
    to the end of its work [s], (n,)."""
    n = round(seconds / PERIOD)
    spent = np.empty(n)
    start = Pose([0.45, 0.0, 0.3], [0.0, 1.0, 0.0, 0.0])
    clock = time.perf_counter
    begin = clock() + 0.01
    for k in range(n):
        i = first + k
        deadline = begin + k * PERIOD
        left = deadline - clock()
        if left > SPIN:
            time.sleep(left - SPIN)
        while clock() < deadline:
            pass
        # A cycle's work: the robot's state, the sensor's wrench, the KTC's command.
        t = i * PERIOD
        angle = 2.0 * math.pi * t / 4.0
        offset = 0.05 * np.array([math.cos(angle) - 1.0, math.sin(angle), 0.0])
        tool = Pose(start.position + offset, start.quaternion)
        commanded = Pose(tool.position + 1e-4, start.quaternion)
        joints = np.array([angle, -0.5, 1.2, 0.0, 0.8, 0.1]) + 1e-3 * i
        wrench_raw = np.array([2.0, -1.0, 5.0, 0.01, 0.02, 0.0]) * math.sin(angle)
        wrench_control = wrench_raw - 0.1
        if writer is not None:
            writer.append(t, tool, joints, wrench_raw, wrench_control, commanded)
        spent[k] = clock() - deadline
    return spent


def open_writer(path: Path, background: bool) -> DemonstrationWriter:
    return DemonstrationWriter(
        path,
        robot="benchmark",
        controller="scripted",
        gains={},
        T_tool_sensor=Pose(),
        sensor_frame="sensor",
        background=background,
        overwrite=True,
    )


def run(seconds: float, folder: Path) -> dict[str, np.ndarray]:
    """Each way's cycle times [s], the ways taking turns in rounds of `ROUND`."""
    ways: dict[str, DemonstrationWriter | None] = {
        "no recording": None,
        "background writer": open_writer(folder / "background.h5", True),
        "synchronous writes": open_writer(folder / "synchronous.h5", False),
    }
    spent: dict[str, list[np.ndarray]] = {name: [] for name in ways}
    cycles = 0
    for _ in range(max(1, round(seconds / ROUND))):
        for name, writer in ways.items():
            spent[name].append(control_loop(ROUND, writer, cycles))
        cycles += spent[name][-1].size
    for writer in ways.values():
        if writer is not None:
            writer.close()
            if len(read_demonstration(writer.path)) != cycles:
                raise SystemExit(f"{writer.path} does not hold the {cycles} samples recorded")
    return {name: np.concatenate(times) for name, times in spent.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="per way (default 10)")
    seconds = parser.parse_args(argv).seconds
    console = Console(width=110)
    console.print(
        f"{platform.processor() or platform.machine()} · {os.cpu_count()} cores · Python "
        f"{platform.python_version()} · switch interval {sys.getswitchinterval() * 1e3:.0f} ms"
    )
    with tempfile.TemporaryDirectory() as folder:
        run(ROUND, Path(folder))  # warm up: the first file, the first blocks
        results = run(seconds, Path(folder))
    ways = list(results)
    table = Table(
        title=f"Cycle time from deadline to end of work, {PERIOD * 1e3} ms period, "
        f"{seconds:g} s each",
        title_justify="left",
    )
    table.add_column("")
    for name in ways:
        table.add_column(name, justify="right")
    rows = {
        "p50 [ms]": lambda s: f"{np.percentile(s, 50) * 1e3:.3f}",
        "p99 [ms]": lambda s: f"{np.percentile(s, 99) * 1e3:.3f}",
        "p99.9 [ms]": lambda s: f"{np.percentile(s, 99.9) * 1e3:.3f}",
        "max [ms]": lambda s: f"{s.max() * 1e3:.3f}",
        "missed deadlines": lambda s: f"{int((s > PERIOD).sum())} of {s.size}",
    }
    for label, cell in rows.items():
        table.add_row(label, *(cell(results[name]) for name in ways))
    console.print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
