"""A teaching session on any cell (the real one through `hrca.hardware`, or the twin): a person
hand-guides the robot with the KTC, the pedal starts and ends the recording, and every cycle
goes to the demonstration file and the event stream as it happens."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hrca.cell.devices import CellDevices
from hrca.cell.events import (
    CycleSample,
    EventBus,
    Message,
    Recorded,
    SafetyStop,
    SessionEnded,
    StepChanged,
)
from hrca.control.admittance import AdmittanceController, KTCStep, Stop
from hrca.control.teaching import TeachingOutcome, run_teaching
from hrca.devices import ForceTorqueSensor, RobotState, SinglePresses, Wrench
from hrca.errors import HrcaError
from hrca.geometry import Pose
from hrca.recording import DemonstrationWriter
from hrca.sim.drive_train import DriveTrain


def open_demonstration(
    out: Path,
    robot_name: str,
    sensor: ForceTorqueSensor,
    controller: AdmittanceController | DriveTrain,
    T_base_hole: Pose | None = None,
    calibration: dict[str, Any] | None = None,
) -> DemonstrationWriter:
    """The demonstration file of one teaching run, described the same way by every writer:
    with the KTC its gains and its control frame, in the native teach mode the drive train's
    model as the gains; the sensor's frame and `T_tool_sensor` from `sensor`; the
    calibration it ran with (`hrca.cell.calibration.session_record`) where given."""
    if isinstance(controller, AdmittanceController):
        gains = controller.gains
        kind, frame = "ktc", gains.frame.name.lower()
        described = {"stiffness": gains.stiffness, "accommodation": gains.accommodation}
    else:
        kind, frame = "native", "base"
        described = {
            name: getattr(controller, name)
            for name in ("coulomb", "viscous", "gear_ratio", "rotor_inertia")
        }
    return DemonstrationWriter(
        out,
        robot=robot_name,
        controller=kind,
        gains=described,
        T_tool_sensor=sensor.T_tool_sensor,
        sensor_frame="sensor",
        control_frame=frame,
        T_base_hole=T_base_hole,
        calibration=calibration,
        overwrite=True,
    )


#: The steps of a teaching session and what the person must do in each.
PROMPTS = {
    "wait_for_start": "Hands off the tool, then press the pedal to start teaching.",
    "teaching": "Guide the tool through the insertion; press the pedal to end.",
    "done": "Recorded.",
    "failed": "The robot holds still.",
}
SESSION = "teaching"

log = logging.getLogger(__name__)


class TeachingSession:
    """One demonstration on `devices`, real or twin: a person hand-guides the robot with the
    KTC; the pedal starts and ends the recording; every cycle goes to the event stream, and to
    the demonstration file as it happens where it brought a new robot state (a cycle whose
    reply was lost on the link repeats the last state: it is counted and reported, not
    recorded twice).

    Parameters
    ----------
    devices : CellDevices
        Robot, sensor and pedal (connected when `run` is called).
    controller : AdmittanceController
        The KTC (its core is compiled here, before any link is opened).
    out : Path, optional
        The demonstration file (HDF5) to write (None: record nothing, e.g. in an experiment
        that only measures).
    robot_name : str
        The robot as the file names it.
    events : EventBus, optional
        Where to publish (a new bus by default).
    start_timeout, max_duration : float
        Longest wait for the first press, and longest demonstration [s].
    on_cycle : callable, optional
        Called every cycle with (state, wrench, KTC step) after the sample is recorded (the
        twin's simulated teacher moves there).
    calibration : dict, optional
        The calibration the session runs with, recorded in the file
        (`hrca.cell.calibration.session_record`).
    """

    def __init__(
        self,
        devices: CellDevices,
        controller: AdmittanceController,
        out: Path | None,
        robot_name: str,
        events: EventBus | None = None,
        start_timeout: float = 120.0,
        max_duration: float = 300.0,
        on_cycle: Callable[[RobotState, Wrench, KTCStep], None] | None = None,
        calibration: dict[str, Any] | None = None,
    ) -> None:
        if devices.pedal is None:
            raise HrcaError("teaching needs a pedal; the cell has none")
        self.devices, self.controller = devices, controller
        self.out, self.robot_name = (None if out is None else Path(out)), robot_name
        self.events = events or EventBus()
        self.start_timeout, self.max_duration = start_timeout, max_duration
        self.on_cycle = on_cycle
        self.calibration = calibration
        idle = Pose([0.5, 0.0, 0.5])  # compile the KTC's core now, not in the first cycle
        controller.reset(idle)
        controller.step(idle, np.zeros(6), 0.0, False)

    def run(self, holes: Sequence[Pose] = ()) -> TeachingOutcome:
        """Wait (up to `start_timeout`) for a press with no one touching the tool, tare there,
        then teach until the next press (or a stop, or `max_duration`). `holes` (T_base_hole)
        are the holes found before teaching: the one nearest the tool's tip at the end is
        stored as the demonstrated hole.

        Raises
        ------
        HrcaError
            If the pedal is not pressed within `start_timeout`, or a device (or the
            recording) fails mid-demonstration: the robot then holds, and the failure is
            published as a safety stop and the session's end.
        """
        robot, sensor = self.devices.robot, self.devices.sensor
        assert self.devices.pedal is not None
        pedal = SinglePresses(self.devices.pedal, self.devices.clock)  # no bounce ends it
        self._step("wait_for_start")
        if pedal.wait(self.start_timeout) is None:
            message = f"no pedal press within {self.start_timeout:.0f} s: teaching not started"
            self._end(False, message)
            raise HrcaError(message)
        state = robot.state()
        self.controller.tare(sensor.read().as_array(), state.tool)
        recording = (
            contextlib.nullcontext()
            if self.out is None
            else open_demonstration(
                self.out, self.robot_name, sensor, self.controller, calibration=self.calibration
            )
        )
        with recording as writer:
            if writer is not None:
                writer.event(state.time, "pedal")
            self._step("teaching")

            stale = 0  # cycles whose robot state was not new (a reply lost on the link)
            last_time = -np.inf
            published = 0  # the samples on disk last published (the writer's thread adds)

            def cycle(state: RobotState, wrench: Wrench, step: KTCStep) -> bool:
                nonlocal stale, last_time, published
                fresh = state.time > last_time
                last_time = max(last_time, state.time)
                stale += not fresh
                if writer is not None and fresh:
                    writer.append(
                        state.time,
                        state.tool,
                        state.joints,
                        wrench.as_array(),
                        step.wrench,
                        step.command,
                    )
                    durable = writer.durable  # grows as the writer's thread flushes blocks
                    if durable > published:
                        published = durable
                        path = str(writer.partial_path)
                        self.events.publish(Recorded(state.time, path, durable))
                self.events.publish(CycleSample(state.time, state, step.command, wrench))
                if self.on_cycle is not None:
                    self.on_cycle(state, wrench, step)
                press = pedal.poll()
                if press is not None and writer is not None:
                    writer.event(press.time, "pedal")
                return press is not None

            try:
                outcome = run_teaching(robot, sensor, self.controller, cycle, self.max_duration)
            except HrcaError as error:  # a device failed mid-demonstration: hold, then say so
                robot.hold()
                message = f"teaching stopped, the robot holds: {error}"
                self.events.publish(SafetyStop(robot.state().time, message))
                if writer is not None:
                    with contextlib.suppress(HrcaError, OSError):  # the writer may be what failed
                        writer.event(robot.state().time, "stop:ERROR")
                self._step("failed")
                self._end(False, message)
                raise
            end = robot.hold()  # the person let go: the robot holds where it was left
            if stale:
                text = f"{stale} cycles brought no new robot state (lost replies); not recorded"
                log.warning(text)
                self.events.publish(Message(end.time, "warning", text))
            if outcome.stop is not Stop.NONE:
                self.events.publish(SafetyStop(end.time, f"the KTC stopped: {outcome.stop.name}"))
            if writer is not None:
                if outcome.stop is not Stop.NONE:
                    writer.event(end.time, f"stop:{outcome.stop.name}")
                if holes:
                    tip = end.tool.position
                    nearest = min(holes, key=lambda h: float(np.linalg.norm(h.position - tip)))
                    writer.set_hole(nearest)
        stopped = outcome.stop is not Stop.NONE
        self._step("failed" if stopped else "done")
        self._end(
            not stopped,
            f"{outcome.cycles} cycles ({outcome.duration:.1f} s) taught"
            + ("" if self.out is None else f", recorded to {self.out}")
            + (f"; stopped: {outcome.stop.name}" if stopped else ""),
        )
        return outcome

    def _step(self, step: str) -> None:
        self.events.publish(StepChanged(self.devices.clock.now(), SESSION, step, PROMPTS[step]))

    def _end(self, success: bool, message: str) -> None:
        self.events.publish(SessionEnded(self.devices.clock.now(), SESSION, success, message))
