"""Cost of one KTC step (the admittance law with its wrench pipeline and safety limits):
goal ≤ 20 µs, so a 3.5 ms robot cycle spends < 1 % on it.

Run:  python benchmarks/ktc_step.py [--quick]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from hrca.control.admittance import AdmittanceController, ControlFrame, KTCGains, SafetyLimits
from hrca.geometry import Pose

PERIOD = 0.0035


def step_cost(frame: ControlFrame, steps: int) -> float:
    """Median over 5 runs of the mean cost [µs] of one step with a noisy push."""
    controller = AdmittanceController(
        KTCGains(frame=frame), SafetyLimits(), PERIOD, Pose([0.0, 0.0, -0.145])
    )
    start = Pose([0.45, 0.0, 0.3], [0.0, 1.0, 0.0, 0.0])
    rng = np.random.default_rng(0)
    wrenches = np.array([5.0, -3.0, 2.0, 0.1, 0.0, -0.1]) + rng.normal(0, 0.05, (steps, 6))
    runs = []
    for _ in range(5):
        controller.reset(start)
        pose = start
        begin = time.perf_counter()
        for wrench in wrenches:
            pose = controller.step(pose, wrench, 0.001, False).command
        runs.append((time.perf_counter() - begin) / steps * 1e6)
    return float(np.median(runs))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (smoke test)")
    steps = 2_000 if parser.parse_args(argv).quick else 20_000
    step_cost(ControlFrame.BASE, 10)  # compile and warm up
    console = Console(width=100)
    console.print(
        f"{platform.processor() or platform.machine()} · Python {platform.python_version()}"
    )
    table = Table(title="One KTC step", title_justify="left")
    for column in ("control frame", "hrca [µs]", "goal [µs]", "share of a 3.5 ms cycle"):
        table.add_column(column, justify="right")
    for frame in ControlFrame:
        cost = step_cost(frame, steps)
        table.add_row(
            frame.name.lower(), f"{cost:.1f}", "≤ 20", f"{100 * cost * 1e-6 / PERIOD:.2f} %"
        )
    console.print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
