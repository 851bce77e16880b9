"""Running the KTC on a robot and its wrist sensor: one loop for the twin and the real cell."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from hrca.control.admittance import AdmittanceController, KTCStep, Stop
from hrca.devices import ForceTorqueSensor, Robot, RobotState, Wrench

#: Called every cycle with what was measured and what the controller decided; returns True to
#: end the teaching (e.g. the step signal was pressed).
CycleHook = Callable[[RobotState, Wrench, KTCStep], bool]


@dataclass(frozen=True)
class TeachingOutcome:
    """How a teaching run ended: cycles run, simulated or wall duration [s], and the stop
    reason (Stop.NONE when the hook ended it)."""

    cycles: int
    duration: float
    stop: Stop


def run_teaching(
    robot: Robot,
    sensor: ForceTorqueSensor,
    controller: AdmittanceController,
    on_cycle: CycleHook,
    max_duration: float,
) -> TeachingOutcome:
    """Hand-guide the robot: every cycle read the pose and the wrench, step the controller and
    command its pose, until `on_cycle` returns True, the controller stops (the robot then
    holds), or `max_duration` [s] passes."""
    state = robot.state()
    controller.reset(state.tool)
    start, cycles = state.time, 0
    while state.time - start < max_duration:
        wrench = sensor.read()
        step = controller.step(
            state.tool, wrench.as_array(), state.time - wrench.time, wrench.saturated
        )
        cycles += 1
        if step.stop:
            robot.hold()
            return TeachingOutcome(cycles, state.time - start, step.stop)
        state = robot.command(step.command)
        if on_cycle(state, wrench, step):
            break
    return TeachingOutcome(cycles, state.time - start, Stop.NONE)
