"""The simulated worker of the collaborative task: presses the pedal when the bar is placed,
and, while the robot holds the inserted bolt, puts the second bar onto it and tightens the
nut, as a person would, then presses the pedal again.

The second bar is pushed down onto the bolt (`bar_force` along the bolt, ramped in over
`ramp` and held for `press_time`); the nut's tightening torque (`nut_torque` about the bolt's
axis, ramped in and held for `tighten_time`) comes on top. Both act on the held tool, base
frame. Step names are the task's (`hrca.assembly.task.Step` values).

With a hand (`hrca.sim.hand_body.SimHand`) the worker does it with its hand in the camera's
view instead, and presses no pedal: it carries the bar in from beside the table and sets it
into the stationary gripper; in HOLD it reaches to the bolt, pushes the second bar and
tightens the nut (the same forces, from when the hand arrives), and takes the hand away
again. Its timing is drawn from its own random stream (`HandMotion`'s ranges); now and then
it lingers in the insertion zone after the work or leaves it briefly for a second look, as
people do. `finished` says when it was done with each step (the start of its last retreat).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hrca.errors import InvalidInputError
from hrca.geometry import Pose
from hrca.sim.cell import SimCell
from hrca.sim.hand_body import HandPath, SimHand, pointing_pose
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


@dataclass(frozen=True)
class HandMotion:
    """Where the worker's hand goes and the ranges its timing is drawn from (uniformly, anew
    in every step), base frame, SI units.

    Parameters
    ----------
    shoulder : tuple of float, (3,)
        The worker's shoulder: the hand points away from it [m].
    rest : tuple of float, (3,)
        The palm at rest, beside the table out of the camera's view [m].
    aside : tuple of float, (3,)
        The palm on a second look: pulled back out of the insertion zone, and more than
        12 cm clear of it [m].
    pitch_deg : float
        How far the fingers point below the horizontal [deg].
    bar_grasp : tuple of float, (3,)
        The palm in the bar frame while it carries the bar (at its free end) [m].
    slide_in : float
        The bar slides into the jaws along its length over the last `slide_in` [m].
    work_offset : float
        In HOLD the palm is this far from the bolt, horizontally towards the shoulder [m].
    work_height : float
        ... and this far above the bar's top face [m].
    lift : float
        How far the hand lifts off the bar when it lingers [m].
    reaction : tuple of float, (2,)
        From the step's start to the hand's first move [s].
    reach : tuple of float, (2,)
        Reaching from rest to the bar's place or the bolt [s].
    place : tuple of float, (2,)
        Setting the bar into the jaws, the hand at its place [s].
    press, tighten : tuple of float, (2,)
        Pushing the second bar and tightening the nut (`WorkerParams.press_time` and
        `tighten_time` in this mode) [s].
    linger_probability : float
        How often the hand stays in the zone, still, after the work.
    linger : tuple of float, (2,)
        For how long [s].
    second_look_probability : float
        How often the hand leaves the zone briefly and comes back before it is done.
    leg : float
        Each move of a second look, out and back [s].
    away : tuple of float, (2,)
        How long the hand stays aside on a second look [s].
    retreat : tuple of float, (2,)
        Taking the hand back to rest at the end [s].
    """

    shoulder: tuple[float, float, float] = (0.95, 0.20, 0.45)
    rest: tuple[float, float, float] = (0.85, 0.30, 0.22)
    aside: tuple[float, float, float] = (0.92, 0.28, 0.30)
    pitch_deg: float = 20.0
    bar_grasp: tuple[float, float, float] = (0.085, 0.0, 0.03)
    slide_in: float = 0.05
    work_offset: float = 0.09
    work_height: float = 0.035
    lift: float = 0.03
    reaction: tuple[float, float] = (0.3, 1.5)
    reach: tuple[float, float] = (0.8, 1.4)
    place: tuple[float, float] = (0.3, 0.8)
    press: tuple[float, float] = (0.8, 1.4)
    tighten: tuple[float, float] = (1.0, 2.0)
    linger_probability: float = 0.4
    linger: tuple[float, float] = (0.3, 1.5)
    second_look_probability: float = 0.25
    leg: float = 0.3
    away: tuple[float, float] = (0.0, 0.2)
    retreat: tuple[float, float] = (0.6, 1.2)


class SimulatedWorker:
    """Acts in `cell` through its pedal when the task enters a step (`on_step(name)`), or
    with its hand in view.

    Parameters
    ----------
    cell : SimCell
        The cell; the worker pushes on the held tool with `cell.push`.
    pedal : SimStepSignal
        The pedal the worker presses (not with a hand).
    params : WorkerParams, optional
        Timing, forces and torque (default: `WorkerParams()`; with a hand its forces and
        `ramp`, the timing from `motion`).
    hand : SimHand, optional
        The worker's hand in the cell: it carries the bar in (it takes it now) and does the
        work in view; None: the pedal, as before.
    motion : HandMotion, optional
        How the hand moves (default: `HandMotion()`).
    rng : numpy.random.Generator, optional
        The worker's stream (`hrca.randomness.Stream.WORKER`); needed with a hand.

    Attributes
    ----------
    finished : dict of str to float
        With a hand: for "wait_for_bar" and "hold", when the worker was done with that step
        (the bar set, the nut tightened, no more second looks): the start of its last
        retreat [s].
    behaviour : dict of str to list of str
        With a hand: for each of those steps, what the hand did after the work ("lingered",
        "second look"; empty: it went straight back).
    path : HandPath or None
        The hand's whole path so far (None without a hand).

    Raises
    ------
    InvalidInputError
        If a hand is given without a random stream.
    """

    def __init__(
        self,
        cell: SimCell,
        pedal: SimStepSignal,
        params: WorkerParams | None = None,
        hand: SimHand | None = None,
        motion: HandMotion | None = None,
        rng: np.random.Generator | None = None,
    ):
        if hand is not None and not isinstance(rng, np.random.Generator):
            raise InvalidInputError(
                f"a worker with a hand needs a numpy.random.Generator, got {type(rng).__name__}"
            )
        self.cell, self.pedal = cell, pedal
        self.params = params or WorkerParams()
        self.hand, self.rng = hand, rng
        self.motion = motion or HandMotion()
        self.finished: dict[str, float] = {}
        self.behaviour: dict[str, list[str]] = {}
        self.path: HandPath | None = None
        self._forces = self.params  # the timing of the push and the torque now
        self._assembling_since: float | None = None
        self._set_down_at: float | None = None
        if hand is not None:
            self._take_bar(hand)
        cell.on_step(self._act)

    def on_step(self, step: str) -> None:
        """The task began `step`: press the pedal once the bar is placed; assemble in HOLD
        (with a hand: place the bar, and assemble in HOLD, in view).

        Parameters
        ----------
        step : str
            The step's name (a `hrca.assembly.task.Step` value).
        """
        p, now = self.params, self.cell.time
        if self.hand is not None and step in ("wait_for_bar", "hold"):
            (self._place_bar if step == "wait_for_bar" else self._assemble)(now)
        elif step == "wait_for_bar":
            self.pedal.press_at(now + p.place_time)
        elif step == "hold":
            self._assembling_since = now
            self.pedal.press_at(now + p.press_time + p.tighten_time + p.pause)
        elif step in ("release", "done", "failed"):
            self._assembling_since = None
            self.cell.push(np.zeros(3))

    # -- with a hand ---------------------------------------------------------------------------

    def _pose(self, palm) -> Pose:
        return pointing_pose(palm, self.motion.shoulder, self.motion.pitch_deg)

    def _draw(self, bounds: tuple[float, float]) -> float:
        assert self.rng is not None
        return float(self.rng.uniform(*bounds))

    def _take_bar(self, hand: SimHand) -> None:
        """Start at rest, holding the bar (taken out of the stationary gripper)."""
        T_base_bar = self.cell.scene.T_base_bar
        self._place = self._pose(T_base_bar.transform(self.motion.bar_grasp))
        self.path = HandPath(self._pose(self.motion.rest), self.cell.time)
        hand.follow(self.path)
        hand.carry_bar(self._place.inverse() @ T_base_bar)

    def _place_bar(self, now: float) -> None:
        m, path = self.motion, self.path
        assert path is not None
        T_base_bar = self.cell.scene.T_base_bar
        slide = T_base_bar.transform(np.add(m.bar_grasp, [m.slide_in, 0.0, 0.02]))
        path.stay_until(now + self._draw(m.reaction))
        reach = self._draw(m.reach)
        path.move(self._pose(slide), 0.7 * reach)
        path.move(self._place, 0.3 * reach)
        self._set_down_at = path.stay(self._draw(m.place))
        self._finish("wait_for_bar", self._place)

    def _assemble(self, now: float) -> None:
        m, path = self.motion, self.path
        assert path is not None
        bolt = self.cell.bolt_pose().position
        towards = np.subtract(m.shoulder, bolt)[:2]
        towards /= np.linalg.norm(towards)
        palm = np.array([*(bolt[:2] + m.work_offset * towards), 0.0])
        palm[2] = self.cell.scene.T_base_bar.position[2] + m.work_height
        work = self._pose(palm)
        path.stay_until(now + self._draw(m.reaction))
        self._assembling_since = path.move(work, self._draw(m.reach))
        self._forces = replace(
            self.params, press_time=self._draw(m.press), tighten_time=self._draw(m.tighten)
        )
        path.stay(self._forces.press_time + self._forces.tighten_time)
        self._finish("hold", work)

    def _finish(self, step: str, at: Pose) -> None:
        """Maybe linger or take a second look, then go back to rest; note when it was done."""
        m, path = self.motion, self.path
        assert path is not None
        assert self.rng is not None
        behaviour = self.behaviour.setdefault(step, [])
        if self.rng.uniform() < m.linger_probability:
            behaviour.append("lingered")
            lifted = Pose(at.position + np.array([0.0, 0.0, m.lift]), at.quaternion)
            path.move(lifted, 0.3)
            path.stay(self._draw(m.linger))
        if self.rng.uniform() < m.second_look_probability:
            behaviour.append("second look")
            back = path.goal
            path.move(self._pose(m.aside), m.leg)
            path.stay(self._draw(m.away))
            path.move(back, m.leg)
            path.stay(0.3)
        self.finished[step] = path.end
        path.move(self._pose(m.rest), self._draw(m.retreat))

    # -- every physics step --------------------------------------------------------------------

    def _act(self) -> None:
        if self._set_down_at is not None and self.cell.time >= self._set_down_at:
            assert self.hand is not None
            self.hand.set_bar_down()
            self._set_down_at = None
        if self._assembling_since is None:
            return
        p = self._forces
        t = self.cell.time - self._assembling_since
        if t < 0.0:  # the hand is not at the bolt yet
            return
        if t > p.press_time + p.tighten_time:
            self.cell.push(np.zeros(3))
            self._assembling_since = None  # done: let go once (until the next HOLD)
            return
        axis = _z_axis(self.cell.tool_pose().quaternion)  # along the bolt
        force = p.bar_force * min(1.0, t / p.ramp) * axis
        twist = p.nut_torque * min(1.0, max(0.0, t - p.press_time) / p.ramp)
        self.cell.push(force, twist * axis if t > p.press_time else np.zeros(3))


def _z_axis(q: np.ndarray) -> np.ndarray:
    """The z axis (3,) of the frame turned by the unit quaternion `q` (w, x, y, z):
    `quat_rotate(q, [0, 0, 1])` in scalars, its operations in its order (the same values;
    the worker needs it every physics step of the hold)."""
    w, x, y, z = (float(c) for c in q)
    t0, t1, t2 = 2.0 * (y * 1.0 - z * 0.0), 2.0 * (z * 0.0 - x * 1.0), 2.0 * (x * 0.0 - y * 0.0)
    return np.array(
        (
            0.0 + w * t0 + (y * t2 - z * t1),
            0.0 + w * t1 + (z * t0 - x * t2),
            1.0 + w * t2 + (x * t1 - y * t0),
        )
    )
