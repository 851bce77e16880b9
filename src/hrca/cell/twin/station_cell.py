"""The twin as an operator station's cell: a scene with the bar placed (a new one after
every session, as a worker brings new parts), paced to real time so that a person watches
it at its own speed; the simulated teacher's hand guides the robot when the operator starts
a demonstration, and the simulated worker adds the parts in HOLD, but only the operator
presses the pedal in an assembly (the worker's presses go nowhere)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from numpy.typing import NDArray

from hrca.assembly.skill import Skill
from hrca.assembly.task import TaskSettings
from hrca.cell.assembly import AssemblySession
from hrca.cell.devices import CellDevices, Wrap, build_controller
from hrca.cell.events import EventBus, StepChanged
from hrca.cell.station_cell import AssemblyRun, StationCell, Truth
from hrca.cell.teaching import TeachingSession
from hrca.cell.twin.assembly import score_twin_run
from hrca.cell.twin.devices import calibrate_tool_load, twin_devices
from hrca.cell.twin.teaching import TWIN_ROBOT
from hrca.control.admittance import KTCStep, ToolLoad
from hrca.control.teaching import TeachingOutcome
from hrca.devices import RGBDFrame, RobotState, Wrench
from hrca.errors import HrcaError
from hrca.randomness import Stream, stream
from hrca.sim.arm_kinematics import ArmKinematics
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.carry import bar_pose_now, hole_poses_now
from hrca.sim.cell import SimCell
from hrca.sim.pacing import RealTimePacer
from hrca.sim.pedal import SimStepSignal
from hrca.sim.robot import SimRobot
from hrca.sim.teacher import SimulatedTeacher
from hrca.sim.worker import SimulatedWorker
from hrca.vision.pipeline import Detector

if TYPE_CHECKING:
    from hrca.cell.rerun_record import RerunRecorder


class TwinStationCell(StationCell):
    """Scenes `seed`, `seed + 1`, … in turn, each with its devices connected while it is the
    current one.

    Parameters
    ----------
    seed : int
        The first scene's seed (bar placement; the devices' noise from its streams).
    rate : float
        Simulated seconds per wall second (1: real time).
    person : int
        The simulated teacher's seed.
    live_period : float
        How often `on_live` is shown the camera's colour image while a session runs
        [simulated s] (a render of ≈ 10 ms that draws nothing from the camera's noise).
    """

    name = "MuJoCo twin"

    def __init__(
        self, seed: int = 1, rate: float = 1.0, person: int = 100, live_period: float = 0.5
    ) -> None:
        self.seed, self.rate, self.person = seed, rate, person
        self.live_period = live_period
        self._load: ToolLoad | None = None
        self._kinematics: ArmKinematics | None = None
        self._place(seed)

    def _place(self, seed: int) -> None:
        """A new scene `seed`: the bar placed, the bolt in the gripper, the devices connected."""
        self.seed = seed
        self.cell = SimCell.from_seed(seed)
        self.devices: CellDevices = twin_devices(self.cell, seed)
        self.devices.__enter__()
        self.pacer = RealTimePacer(self.cell, self.rate)
        self.cell.advance(0.1)
        self._next_live = self.cell.time
        self.cell.on_step(self._live)

    def _live(self) -> None:
        if self.on_live is not None and self.cell.time >= self._next_live:
            self._next_live = self.cell.time + self.live_period
            self.on_live(self.preview())

    def next_scene(self) -> None:
        """Bring the next bar (scene `seed + 1`)."""
        self.close()
        self._place(self.seed + 1)

    def teach(self, wrap: Wrap, out: Path, events: EventBus) -> TeachingOutcome:
        """The simulated teacher demonstrates the insertion into the scene's target hole once
        the operator presses the pedal, and presses it when the bolt is in."""
        cell, devices = self.cell, self.devices
        robot = devices.robot
        assert isinstance(robot, SimRobot)
        assert isinstance(devices.pedal, SimStepSignal)
        self.pacer.restart()
        if self._load is None:  # the same tool in every scene: calibrated once
            self._load = calibrate_tool_load(robot, devices.sensor)
        hole = cell.scene.hole_poses()[cell.scene.target_hole]
        session_devices = wrap(devices)
        controller = build_controller(session_devices, tool=self._load)
        pedal = devices.pedal
        hands: list[SimulatedTeacher] = []

        def guide(state: RobotState, wrench: Wrench, step: KTCStep) -> None:
            if not hands:  # the person takes the tool once the pedal is pressed, not before
                rng = stream(self.person, Stream.PERSON)
                hands.append(SimulatedTeacher(cell, state.tool, hole, rng, None))
            hands[0].update()
            if hands[0].done:
                pedal.press()

        session = TeachingSession(
            session_devices,
            controller,
            out,
            TWIN_ROBOT,
            events,
            max_duration=60.0,
            on_cycle=guide,
        )
        try:
            return session.run([hole])
        finally:
            if hands:
                hands[0].release()
            self.next_scene()  # the bolt is in the hole: new parts

    def assemble(
        self,
        wrap: Wrap,
        skill: Skill,
        detector: Detector,
        hole: int | None,
        events: EventBus,
        settings: TaskSettings | None = None,
    ) -> AssemblyRun:
        """An assembly on the current scene, scored against its truth; then the next bar."""
        cell, devices = self.cell, self.devices
        self.pacer.restart()
        worker = SimulatedWorker(cell, SimStepSignal(cell))  # its presses go nowhere
        events.subscribe(
            lambda event: worker.on_step(event.step) if isinstance(event, StepChanged) else None
        )
        session = AssemblySession(wrap(devices), detector, skill, settings, events)
        try:
            outcome = session.run(hole, stream(self.seed, Stream.HOLE_CHOICE))
            run = score_twin_run(cell, skill, outcome, self.seed)
        finally:
            seed = self.seed
            self.next_scene()
        return AssemblyRun(outcome, run.localization_error, {"scene_seed": seed})

    def look(self) -> RGBDFrame:
        """A frame of the scene as it is."""
        camera = self.devices.camera
        if camera is None:
            raise HrcaError("the twin was built without a camera")
        return camera.capture()

    def link_positions(self, joints: NDArray) -> NDArray:
        if self._kinematics is None:
            self._kinematics = ArmKinematics(self.cell.model)
        return self._kinematics.joint_origins(joints)

    def recorder(self, path: Path, name: str, events: EventBus) -> RerunRecorder:
        from hrca.cell.rerun_record import RerunRecorder  # rerun-sdk: only where recording

        return RerunRecorder(path, name).attach_twin(self.cell, events)

    def preview(self) -> NDArray:
        camera = self.devices.camera
        assert isinstance(camera, SimRGBDCamera)
        return camera.preview()

    def truth(self) -> Truth:
        bar = self.cell.scene.bar
        size = (bar.length, bar.width, bar.thickness)
        return Truth(bar_pose_now(self.cell), size, tuple(hole_poses_now(self.cell)))

    def close(self) -> None:
        self.devices.__exit__(None, None, None)
