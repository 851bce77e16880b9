"""The simulated worker of the collaborative task: presses the pedal when the bar is placed,
and, while the robot holds the inserted bolt, puts the second bar onto it and tightens the
nut, as a person would, then presses the pedal again.

The second bar is pushed down onto the bolt (`bar_force` along the bolt, ramped in over
`ramp` and held for `press_time`); the nut's tightening torque (`nut_torque` about the bolt's
axis, ramped in and held for `tighten_time`) comes on top. Both act on the held tool, base
frame. Step names are the task's (`hrca.assembly.task.Step` values).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrca.geometry import quat_rotate
from hrca.sim.cell import SimCell
from hrca.sim.pedal import SimStepSignal


@dataclass(frozen=True)
class WorkerParams:
    """Timing, forces and torque of the simulated worker.

    Parameters
    ----------
    place_time : float
        From WAIT_FOR_BAR to the pedal press: placing the bar [s].
    bar_force : float
        The push along the bolt that seats the second bar [N].
    ramp : float
        Ramp-in of the push and of the nut's torque [s].
    press_time : float
        How long the bar is pushed before the nut is tightened [s].
    nut_torque : float
        The nut's tightening torque about the bolt's axis [N·m].
    tighten_time : float
        How long the nut is tightened [s].
    pause : float
        From the end of the tightening to the pedal press [s].
    """

    place_time: float = 1.0
    bar_force: float = 20.0
    ramp: float = 0.3
    press_time: float = 1.0
    nut_torque: float = 3.0
    tighten_time: float = 1.5
    pause: float = 0.3


class SimulatedWorker:
    """Acts in `cell` through its pedal when the task enters a step (`on_step(name)`).

    Parameters
    ----------
    cell : SimCell
        The cell; the worker pushes on the held tool with `cell.push`.
    pedal : SimStepSignal
        The pedal the worker presses.
    params : WorkerParams, optional
        Timing, forces and torque (default: `WorkerParams()`).
    """

    def __init__(self, cell: SimCell, pedal: SimStepSignal, params: WorkerParams | None = None):
        self.cell, self.pedal = cell, pedal
        self.params = params or WorkerParams()
        self._assembling_since: float | None = None
        cell.on_step(self._act)

    def on_step(self, step: str) -> None:
        """The task began `step`: press the pedal once the bar is placed; assemble in HOLD.

        Parameters
        ----------
        step : str
            The step's name (a `hrca.assembly.task.Step` value).
        """
        p, now = self.params, self.cell.time
        if step == "wait_for_bar":
            self.pedal.press_at(now + p.place_time)
        elif step == "hold":
            self._assembling_since = now
            self.pedal.press_at(now + p.press_time + p.tighten_time + p.pause)
        elif step in ("release", "done", "failed"):
            self._assembling_since = None
            self.cell.push(np.zeros(3))

    def _act(self) -> None:
        if self._assembling_since is None:
            return
        p = self.params
        t = self.cell.time - self._assembling_since
        if t > p.press_time + p.tighten_time:
            self.cell.push(np.zeros(3))
            return
        axis = quat_rotate(self.cell.tool_pose().quaternion, [0.0, 0.0, 1.0])  # along the bolt
        force = p.bar_force * min(1.0, t / p.ramp) * axis
        twist = p.nut_torque * min(1.0, max(0.0, t - p.press_time) / p.ramp)
        self.cell.push(force, twist * axis if t > p.press_time else np.zeros(3))
