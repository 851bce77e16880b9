"""A control loop at the MELFA CR800 period against the fake controller, with its timing
statistics. The figures are printed (run with -s) and recorded as test properties; the
assertions check behaviour, not wall-clock bounds (the test machine is shared)."""

import math

import numpy as np
from hardware_fakes import melfa_robot, wait_for

from hrca.geometry import Pose


def run_loop(fake, duration: float, record_property) -> None:
    # The real reply timeout (two periods); a shared test machine can starve the loop for
    # tens of ms, so more lost cycles in a row are allowed than a real cell would.
    with melfa_robot(fake, max_lost=50, reply_timeout=None) as robot:
        start = robot.state().tool
        cycles = round(duration / robot.period)
        for k in range(1, cycles + 1):
            angle = 2.0 * math.pi * k * robot.period  # a 5 mm circle once a second
            offset = 0.005 * np.array([math.cos(angle) - 1.0, math.sin(angle), 0.0])
            target = Pose(start.position + offset, start.quaternion)
            state = robot.command(target)
        figures = robot.statistics()
    print(
        f"\nMxt loop {duration:g} s at {1e3 * robot.period:.1f} ms: {figures.cycles} cycles, "
        f"p50 {1e3 * figures.cycle_p50:.3f} ms, p99 {1e3 * figures.cycle_p99:.3f} ms, "
        f"max {1e3 * figures.cycle_max:.3f} ms, missed {figures.missed_cycles}, "
        f"lost {figures.lost}, late {figures.late}, controller timeouts "
        f"{figures.controller_timeouts}"
    )
    for name, value in vars(figures).items():
        record_property(name, value)
    assert figures.cycles > cycles  # the MOVEs and the NULLs of connect
    assert figures.answered + figures.lost == figures.cycles
    assert figures.answered >= 0.9 * figures.cycles
    assert figures.duplicated == figures.reordered == figures.malformed == 0
    assert wait_for(lambda: fake.received[-1]["command"] == 255)
    counters = [r["c_count"] for r in fake.received]
    assert np.all(np.diff(counters) == 1)
    moves = [r for r in fake.received if r["command"] == 1]
    assert len(moves) == cycles
    np.testing.assert_allclose(fake.position_m(), target.position, atol=1e-5)
    if figures.answered == figures.cycles:
        np.testing.assert_allclose(state.tool.position, target.position, atol=1e-5)


def test_one_second_loop(fake_melfa, record_property):
    run_loop(fake_melfa, 1.0, record_property)


def test_ten_second_loop(fake_melfa, record_property):
    run_loop(fake_melfa, 10.0, record_property)
