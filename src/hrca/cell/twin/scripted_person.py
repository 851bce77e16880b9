"""The person at the twin's cell when the twin serves the real drivers (`hrca twin-server`):
it does not hear the session's steps, so it acts on what it sees in the twin.

Each control cycle (`tick`, after the physics of a Mxt command) it looks at the arm and the
bolt:

- *start*: once the arm has stood still (tool slower than `still_speed`) for `settle` [s]
  of simulated time in a Mxt session, the person presses the pedal (assembly: the bar is
  placed, as `SimulatedWorker` does for WAIT_FOR_BAR, its `place_time` later; teaching:
  hands off, start).
- *teaching*: after the start press it takes the tool and guides the bolt into the scene's
  target hole (`SimulatedTeacher`), and presses again when the bolt is in; then lets go.
- *assembly*: once the bolt's tip is 10 mm or more into a true hole (within 1.5 mm of its
  axis) and the arm has stood still for `settle`, it pushes the second bar on and tightens
  the nut, then presses (`SimulatedWorker` in HOLD); it lets go when the bolt is released.

Presses go to `press` (the pedal's event server). One assembly or one demonstration per
person; a new Mxt session that begins before the person's start press only restarts its
stillness clock.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Callable

import numpy as np

from hrca.randomness import Stream, stream
from hrca.sim.carry import hole_poses_now
from hrca.sim.cell import SimCell
from hrca.sim.pedal import SimStepSignal
from hrca.sim.teacher import SimulatedTeacher
from hrca.sim.worker import SimulatedWorker

logger = logging.getLogger(__name__)


class Mode(enum.Enum):
    """What the person does."""

    TEACH = "teach"
    ASSEMBLE = "assemble"


class ScriptedPerson:
    """The person of one teaching or one assembly session.

    Parameters
    ----------
    cell : SimCell
        The twin.
    mode : Mode
        Teach or assemble.
    press : callable
        Presses the pedal.
    seed : int
        The person's draws (the teacher's) come from its own stream of `seed`.
    settle : float
        How long the arm must stand still before the person acts [s].
    still_speed : float
        Below this tool speed the arm stands still [m/s].
    """

    def __init__(
        self,
        cell: SimCell,
        mode: Mode,
        press: Callable[[], None],
        seed: int = 0,
        settle: float = 1.0,
        still_speed: float = 0.002,
    ) -> None:
        self.cell = cell
        self.mode = mode
        self.press = press
        self.seed = seed
        self.settle = settle
        self.still_speed = still_speed
        self.phase = "start"
        self.actions: list[tuple[float, str]] = []
        self._still_since: float | None = None
        self._signal = SimStepSignal(cell)
        self._worker = SimulatedWorker(cell, self._signal)
        self._teacher: SimulatedTeacher | None = None

    def session_began(self) -> None:
        """A new Mxt session: the stillness clock starts again."""
        self._still_since = None

    def tick(self) -> None:
        """Look at the twin after one control cycle and act."""
        now = self.cell.time
        speed = float(np.linalg.norm(self.cell.tool_velocity()[0]))
        if speed > self.still_speed:
            self._still_since = None
        elif self._still_since is None:
            self._still_since = now
        still = self._still_since is not None and now - self._still_since >= self.settle
        if self.phase == "start" and still:
            self._start()
        elif self.phase == "teaching":
            self._guide()
        elif self.phase == "inserting" and still and self._bolt_in():
            self._do("hold: adds the second bar and the nut, then presses", "holding")
            self._worker.on_step("hold")
        elif self.phase == "holding" and not self.cell.bolt_held:
            self._do("lets go of the parts", "done")
            self._worker.on_step("done")
        while self._signal.poll() is not None:
            self.press()

    def _do(self, what: str, phase: str) -> None:
        self.actions.append((self.cell.time, what))
        logger.info("the person %s", what)
        self.phase = phase

    def _start(self) -> None:
        if self.mode is Mode.ASSEMBLE:
            self._do("places the bar and presses", "inserting")
            self._worker.on_step("wait_for_bar")
            return
        self._do("presses to start, hands off", "teaching")
        self.press()
        hole = self.cell.scene.hole_poses()[self.cell.scene.target_hole]
        rng = stream(self.seed, Stream.PERSON)
        self._teacher = SimulatedTeacher(self.cell, self.cell.tool_pose(), hole, rng)

    def _guide(self) -> None:
        assert self._teacher is not None
        self._teacher.update()
        if self._teacher.done:
            self._teacher.release()
            self._do("has the bolt in, presses to end", "done")
            self.press()

    def _bolt_in(self) -> bool:
        """Whether the bolt's tip is 10 mm or more into a true hole, near its axis."""
        tip = self.cell.bolt_pose().position
        for hole in hole_poses_now(self.cell):
            local = hole.inverse().transform(tip)
            if local[2] <= -0.010 and np.hypot(local[0], local[1]) <= 0.0015:
                return True
        return False
