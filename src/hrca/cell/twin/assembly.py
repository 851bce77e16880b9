"""One assembly in the MuJoCo twin, through the same `AssemblySession` as on the real cell: a
randomised bar placement, the simulated worker on the pedal and the parts (or, with the steps
seen by the cell, its hand in view and no pedal), the simulated camera and the chosen
detector in the loop, and the ground truth to score the run against (never given to the
task)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.assembly.correction import CalibrationLearner
from hrca.assembly.skill import Skill
from hrca.assembly.task import TaskOutcome, TaskSettings
from hrca.cell.assembly import AssemblySession
from hrca.cell.devices import Wrap
from hrca.cell.events import EventBus, StepChanged
from hrca.cell.scene_steps import SceneStepSettings
from hrca.cell.twin.devices import twin_devices
from hrca.geometry import Pose, quat_rotate
from hrca.randomness import Stream, stream
from hrca.sim.carry import hole_poses_now
from hrca.sim.cell import SimCell
from hrca.sim.hand_body import HandGeometry, SimHand
from hrca.sim.pedal import SimStepSignal
from hrca.sim.scene import BarGeometry, PlacementRanges, sample_scene
from hrca.sim.worker import SimulatedWorker
from hrca.vision.pipeline import Detector


@dataclass(frozen=True)
class TwinRun:
    """A run in the twin and its score: the outcome, the scene's seed, the bar's yaw [deg],
    the localisation error of the target hole [m] (the true hole nearest where the holes
    could not be numbered and the target was drawn among them) and the tip's distance from the
    demonstrated end pose at the true hole [m] after the insertion (None where the run did
    not get that far), the angle [deg] between the final approach and the hole's axis, and
    where the bolt's tip ended (in the true hole's frame [m]) and whether it was let go."""

    outcome: TaskOutcome
    seed: int
    bar_yaw_deg: float
    localization_error: float | None
    final_error: float | None
    approach_angle_deg: float | None
    bolt_in_hole: NDArray | None
    bolt_released: bool

    @property
    def in_true_hole(self) -> bool:
        """Whether the bolt ended, let go, in the true target hole: its tip 10 mm or more
        below the opening and within 1 mm of the axis (what the task cannot see for itself:
        a bolt pushed down where no bar is any more also reaches its depth)."""
        if self.bolt_in_hole is None or not self.bolt_released:
            return False
        tip = self.bolt_in_hole
        return bool(tip[2] <= -0.010 and np.hypot(tip[0], tip[1]) <= 0.001)


def assemble_in_twin(
    skill: Skill,
    seed: int,
    detector: Detector,
    hole: int | None = None,
    settings: TaskSettings | None = None,
    ranges: PlacementRanges | None = None,
    events: EventBus | None = None,
    bar: BarGeometry | None = None,
    calibration_error: Pose | None = None,
    learner: CalibrationLearner | None = None,
    scenario: Callable[[SimCell, EventBus], None] | None = None,
    scene_steps: SceneStepSettings | None = None,
    wrap: Wrap | None = None,
) -> TwinRun:
    """Place the bar from `seed` (within `ranges`), run an `AssemblySession` for `hole` (None:
    at random, drawn from the seed) with the simulated worker listening to its steps, and
    score it against the scene's ground truth. The sensor's noise, the camera's noise and the
    hole choice each draw from their own stream of the seed; the session publishes on
    `events` (a new bus by default). `bar` changes the bar's geometry (e.g. its holes'
    clearance); `calibration_error` puts the camera's extrinsic calibration off; `learner`
    corrects it by what searches found, kept across runs; `scenario(cell, events)` sets up
    whatever else happens in the cell during the run (e.g. a worker carrying the bar), before
    it starts. With `scene_steps` the cell sees the steps for itself (`AssemblySession`): the
    twin has the worker's hand, which carries the bar in and adds the parts in the camera's
    view, its timing from the worker's stream of the seed, and presses no pedal. The score is
    against where the bar is at the end. `wrap` puts something between the session and the
    twin's devices (e.g. a command monitor, injected faults; the worker still presses the
    twin's own pedal)."""
    scene = sample_scene(seed, ranges, bar)
    cell = SimCell(scene, hand=None if scene_steps is None else HandGeometry())
    devices = twin_devices(cell, seed, calibration_error=calibration_error)
    with devices:
        assert isinstance(devices.pedal, SimStepSignal)
        if scene_steps is None:
            worker = SimulatedWorker(cell, devices.pedal)
        else:
            hand, rng = SimHand(cell), stream(seed, Stream.WORKER)
            worker = SimulatedWorker(cell, devices.pedal, hand=hand, rng=rng)
        session = AssemblySession(
            devices if wrap is None else wrap(devices),
            detector,
            skill,
            settings,
            events,
            learner,
            scene_steps,
        )
        session.events.subscribe(
            lambda event: worker.on_step(event.step) if isinstance(event, StepChanged) else None
        )
        if scenario is not None:
            scenario(cell, session.events)
        outcome = session.run(hole, stream(seed, Stream.HOLE_CHOICE))
        return score_twin_run(cell, skill, outcome, seed)


def score_twin_run(cell: SimCell, skill: Skill, outcome: TaskOutcome, seed: int) -> TwinRun:
    """Score `outcome`, an assembly with `skill` in `cell` (of scene `seed`), against the
    ground truth where the bar is now (`TwinRun`)."""
    bolt_tip, released = cell.bolt_pose().position, not cell.bolt_held
    holes = hole_poses_now(cell)
    scene = cell.scene
    yaw = float(
        np.degrees(2.0 * np.arctan2(scene.T_base_bar.quaternion[3], scene.T_base_bar.quaternion[0]))
    )
    localization = final = approach = bolt = None
    if outcome.hole is not None and outcome.T_base_hole is not None:
        truth = holes[outcome.hole]
        if outcome.detections is not None and not outcome.detections.numbered:
            # A target drawn among holes that could not be numbered: its number is the
            # detector's guess; the hole it aimed at is the true one nearest.
            truth = min(holes, key=lambda h: h.distance(outcome.T_base_hole)[0])
        bolt = truth.inverse().transform(bolt_tip)
        localization = float(np.linalg.norm(outcome.T_base_hole.position - truth.position))
        if outcome.measured.shape[0] > 1:
            final = float(np.linalg.norm(outcome.measured[-1] - skill.goal(truth).position))
            approach = _approach_angle(outcome.measured, quat_rotate(truth.quaternion, [0, 0, 1.0]))
    return TwinRun(outcome, seed, yaw, localization, final, approach, bolt, released)


def _approach_angle(positions: np.ndarray, axis: np.ndarray, length: float = 0.01) -> float | None:
    """Angle [deg] between the hole's axis and the tip's path over its last `length` [m]
    before the end of the insertion."""
    end = positions[-1]
    travelled = np.linalg.norm(positions - end, axis=1)
    before = np.flatnonzero(travelled >= length)
    if before.size == 0:
        return None
    direction = end - positions[before[-1]]
    cosine = float(-(direction @ axis) / np.linalg.norm(direction))
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))
