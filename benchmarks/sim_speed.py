"""Speed of the MuJoCo twin: simulated seconds per wall second with control and contact at
1 ms physics steps (goal ≥ 10× real time on one core), and milliseconds per RGB-D frame
(goal ≤ 30 ms).

Run:  python benchmarks/sim_speed.py [--quick]
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from hrca.control.motion import straight_line
from hrca.devices import RobotMode
from hrca.geometry import Pose
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.robot import SimRobot

STIFFNESS = [500.0, 500.0, 800.0, 20.0, 20.0, 20.0]


def physics_only(seconds: float) -> float:
    """Real-time factor of bare mj_step with the servos holding the arm."""
    import mujoco  # after hrca.sim, which picks the headless GL backend

    cell = SimCell.from_seed(0)
    steps = int(seconds / cell.timestep)
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(cell.model, cell.data)
    return seconds / (time.perf_counter() - start)


def position_control(seconds: float) -> float:
    """Real-time factor of position-mode control (IK every 3.5 ms cycle) on a moving tool."""
    cell = SimCell.from_seed(0)
    with SimRobot(cell) as robot:
        home = robot.state().tool
        cycles = int(seconds / robot.period)
        poses = [
            home @ Pose([0.05 * np.sin(2 * np.pi * k / 800), 0.03 * np.sin(2 * np.pi * k / 500), 0])
            for k in range(cycles)
        ]
        start = time.perf_counter()
        for pose in poses:
            robot.command(pose)
        wall = time.perf_counter() - start
    return (cycles * robot.period) / wall


def contact_insertion(seconds: float) -> tuple[float, float]:
    """Real-time factor of stiffness-mode control with the bolt in contact: 3 mm off the
    hole's axis it comes down on the rim and presses on it; and the mean number of contacts."""
    cell = SimCell.from_seed(0)
    hole = cell.scene.target_hole
    offset = Pose([0.003, 0.0, 0.0])
    with SimRobot(cell) as robot:
        above = cell.hole_tool_pose(hole, height=0.001) @ offset
        for pose in straight_line(robot.state().tool, above, 0.2, robot.period):
            robot.command(pose)
        robot.set_mode(RobotMode.STIFFNESS, STIFFNESS)
        below = cell.hole_tool_pose(hole, height=-0.02) @ offset
        path = straight_line(above, below, 0.01, robot.period)
        cycles = int(seconds / robot.period)
        path += [below] * max(0, cycles - len(path))
        contacts = []
        start = time.perf_counter()
        for pose in path[:cycles]:
            robot.command(pose)
            contacts.append(cell.data.ncon)
        wall = time.perf_counter() - start
    return (cycles * robot.period) / wall, float(np.mean(contacts))


def frame_time(frames: int, segmentation: bool) -> float:
    """Milliseconds per RGB-D frame: colour and depth with the depth noise model, and the
    ground-truth segmentation if asked."""
    cell = SimCell.from_seed(0)
    camera = SimRGBDCamera(cell, np.random.default_rng(0), segmentation=segmentation)
    with camera:
        camera.capture()  # first render sets up the GL context
        start = time.perf_counter()
        for _ in range(frames):
            camera.capture()
        return 1e3 * (time.perf_counter() - start) / frames


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    args = parser.parse_args(argv)
    seconds, frames = (1.0, 5) if args.quick else (10.0, 50)
    console = Console(width=110)
    cpu = platform.processor() or "unknown CPU"
    if os.path.exists("/proc/cpuinfo"):
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            names = [line.split(":", 1)[1].strip() for line in info if "model name" in line]
        cpu = names[0] if names else cpu
    console.print(
        f"{cpu} · {os.cpu_count()} cores (one used) · Python {platform.python_version()} · "
        f"mujoco {importlib.metadata.version('mujoco')} · MUJOCO_GL={os.environ.get('MUJOCO_GL')}"
    )
    table = Table(title="MuJoCo twin speed (1 ms physics steps)", title_justify="left")
    for column in ("measurement", "hrca", "real time", "goal"):
        table.add_column(column, justify="right")
    factor, contacts = contact_insertion(seconds)
    table.add_row(
        "bare physics, arm holding [× real time]", f"{physics_only(seconds):.1f}", "1", ""
    )
    table.add_row(
        "position control, IK each cycle [× real time]",
        f"{position_control(seconds):.1f}",
        "1",
        "≥ 10",
    )
    table.add_row(
        f"stiffness control in contact, {contacts:.1f} contacts [× real time]",
        f"{factor:.1f}",
        "1",
        "≥ 10",
    )
    table.add_row(
        "RGB-D frame: colour + depth + noise [ms]",
        f"{frame_time(frames, segmentation=False):.1f}",
        "33 (30 fps)",
        "≤ 30",
    )
    table.add_row(
        "  … with the ground-truth segmentation [ms]",
        f"{frame_time(frames, segmentation=True):.1f}",
        "",
        "",
    )
    console.print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
