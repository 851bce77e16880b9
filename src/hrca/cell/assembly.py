"""An assembly session: the collaborative task (`hrca.assembly.task`) on a cell's devices, real
or twin, publishing what happens as events (`hrca.cell.events`); its steps from the pedal
(the default) or seen by the cell itself (`hrca.cell.scene_steps`, the pedal overriding)."""

from __future__ import annotations

import numpy as np

from hrca.assembly.correction import CalibrationLearner
from hrca.assembly.skill import Skill, SkillPlan
from hrca.assembly.task import AssemblyTask, Step, TaskObserver, TaskOutcome, TaskSettings
from hrca.cell.devices import CellDevices
from hrca.cell.events import (
    CycleSample,
    EventBus,
    FrameCaptured,
    PathPlanned,
    SafetyStop,
    SessionEnded,
    StepChanged,
)
from hrca.cell.scene_steps import SceneStepSettings, SceneStepSignal
from hrca.devices import RGBDFrame, RobotState, SinglePresses, StepSignal, Wrench
from hrca.errors import HrcaError
from hrca.geometry import Pose
from hrca.vision.detections import HoleDetections
from hrca.vision.pipeline import Detector

SESSION = "assembly"


class _Publisher(TaskObserver):
    """The task's reports as events on `bus`, stamped with the cell clock."""

    def __init__(self, bus: EventBus, devices: CellDevices) -> None:
        self.bus, self.clock = bus, devices.clock

    def step(self, step: Step, prompt: str) -> None:
        self.bus.publish(StepChanged(self.clock.now(), SESSION, step.value, prompt))

    def cycle(self, state: RobotState, command: Pose, wrench: Wrench | None) -> None:
        self.bus.publish(CycleSample(state.time, state, command, wrench))

    def frame(self, frame: RGBDFrame, detections: HoleDetections, target: int | None) -> None:
        self.bus.publish(FrameCaptured(self.clock.now(), frame, detections, target))

    def planned(self, plan: SkillPlan, T_base_hole: Pose) -> None:
        self.bus.publish(PathPlanned(self.clock.now(), plan.positions, T_base_hole))

    def stopped(self, reason: str) -> None:
        self.bus.publish(SafetyStop(self.clock.now(), reason))


class AssemblySession:
    """One assembly on `devices` with `skill`, the holes found by `detector`.

    Parameters
    ----------
    devices : CellDevices
        Connected devices with a camera and a pedal (and a gripper, where the cell has one).
    detector : Detector
        Finds the holes in a frame.
    skill : Skill
        The insertion, learned in the hole's frame.
    settings : TaskSettings, optional
        How the task runs.
    events : EventBus, optional
        Where to publish (a new bus by default); subscribe before `run`.
    learner : CalibrationLearner, optional
        Corrects the camera by what the searches found, over runs (`AssemblyTask`).
    scene_steps : SceneStepSettings, optional
        See the steps in the scene instead of waiting for the pedal: a `SceneStepSignal`
        with these settings on the cell's camera, F/T sensor and clock, following the
        session's events, the pedal overriding; it is also the task's zone guard (a hand in
        the insertion zone stops the robot). None (the default): the pedal alone.

    Attributes
    ----------
    signal : StepSignal
        What the task waits on: the pedal, or the scene signal.

    Raises
    ------
    HrcaError
        If the cell has no camera or no pedal.
    """

    def __init__(
        self,
        devices: CellDevices,
        detector: Detector,
        skill: Skill,
        settings: TaskSettings | None = None,
        events: EventBus | None = None,
        learner: CalibrationLearner | None = None,
        scene_steps: SceneStepSettings | None = None,
    ) -> None:
        if devices.camera is None or devices.pedal is None:
            raise HrcaError("assembling needs a camera and a pedal; the cell lacks one")
        self.devices = devices
        self.events = events or EventBus()
        pedal = SinglePresses(devices.pedal, devices.clock)  # a bounce is not the next step
        self.signal: StepSignal = pedal
        guard = None
        if scene_steps is not None:
            guard = SceneStepSignal(
                devices.camera, devices.sensor, devices.clock, pedal, settings=scene_steps
            )
            self.events.subscribe(guard.on_event)
            self.signal = guard
        self.task = AssemblyTask(
            devices.robot,
            devices.sensor,
            devices.camera,
            self.signal,
            detector,
            skill,
            devices.gripper,
            settings,
            _Publisher(self.events, devices),
            learner,
            guard,
        )

    def run(self, hole: int | None = None, rng: np.random.Generator | None = None) -> TaskOutcome:
        """Run the task once for `hole` (None: one of those found, drawn with `rng`); every
        failure ends with the robot holding and the reason in the outcome."""
        outcome = self.task.run(hole, rng)
        self.events.publish(
            SessionEnded(self.devices.clock.now(), SESSION, outcome.success, outcome.message)
        )
        return outcome
