"""A monitor between a session and the robot: every command is checked against the speed,
per-cycle step and workspace limits before it goes on, and counted where it breaks one; the
fastest commanded and measured tool speeds are kept. It never changes a command: it measures
what the session asked of the robot (the drivers refuse what the robot cannot do)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.control.admittance import SafetyLimits
from hrca.devices import Robot, RobotProxy, RobotState
from hrca.geometry import Pose

#: The shortest span the measured tool speed is taken over [s].
SPEED_WINDOW = 0.02


@dataclass(frozen=True)
class CommandLimits:
    """What a command may ask, base frame, SI units.

    Parameters
    ----------
    speed : float
        Commanded tool speed [m/s] (ISO 10218 reduced speed: 0.25).
    step : float
        Commanded tool step per control cycle [m] (the driver's `max_step_m`).
    workspace : tuple of two (x, y, z)
        The box the commanded tool stays in [m], lower and upper corner.
    """

    speed: float = 0.25
    step: float = 0.001
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        SafetyLimits().workspace
    )


class MonitoredRobot(RobotProxy):
    """`robot` with every command checked against `limits`.

    Attributes
    ----------
    commands : int
        Commands sent.
    unsafe_commands : int
        Commands over the speed or the step limit, or outside the workspace.
    max_step_m, max_command_speed_mps, max_tool_speed_mps : float
        The largest commanded step [m], commanded speed and measured tool speed [m/s] (the
        measured speed over at least `SPEED_WINDOW`: a driver stamps its feedback when it
        arrives, and the jitter of arrival would turn a cycle's 0.4 mm into metres per
        second).
    holding : bool
        Whether the robot was last told to hold (no command since).
    """

    def __init__(self, robot: Robot, limits: CommandLimits | None = None) -> None:
        super().__init__(robot)
        self.limits = limits or CommandLimits()
        self.commands = self.unsafe_commands = 0
        self.max_step_m = self.max_command_speed_mps = self.max_tool_speed_mps = 0.0
        self.holding = False
        self._last: NDArray | None = None
        self._measured: deque[RobotState] = deque()

    def command(self, T_base_tool: Pose) -> RobotState:
        """Check `T_base_tool`, count it, and send it on."""
        p = T_base_tool.position
        start = self._last if self._last is not None else self.robot.state().tool.position
        step = float(np.linalg.norm(p - start))
        speed = step / self.period
        low, high = np.array(self.limits.workspace)
        outside = bool(np.any(p < low) or np.any(p > high))
        self.commands += 1
        self.unsafe_commands += (
            speed > self.limits.speed + 1e-9 or step > self.limits.step + 1e-12 or outside
        )
        self.max_step_m = max(self.max_step_m, step)
        self.max_command_speed_mps = max(self.max_command_speed_mps, speed)
        self._last = p.copy()
        self.holding = False
        state = self.robot.command(T_base_tool)
        self._measure(state)
        return state

    def _measure(self, state: RobotState) -> None:
        seen = self._measured
        if seen and state.time <= seen[-1].time:
            return  # a repeated (or reordered) state
        seen.append(state)
        while len(seen) > 2 and state.time - seen[1].time >= SPEED_WINDOW:
            seen.popleft()
        span = state.time - seen[0].time
        if span >= SPEED_WINDOW:
            moved = float(np.linalg.norm(state.tool.position - seen[0].tool.position))
            self.max_tool_speed_mps = max(self.max_tool_speed_mps, moved / span)

    def hold(self) -> RobotState:
        """Hold (the next command is measured from where the robot holds)."""
        state = self.robot.hold()
        self._last = state.tool.position.copy()
        self.holding = True
        return state
