"""One demonstration on any cell (the real one through `hrca.hardware`, or a twin): a person
hand-guides the robot with the KTC, the pedal starts and ends the recording, and every cycle
goes to the demonstration file as it happens."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hrca.control.admittance import AdmittanceController, KTCStep, Stop
from hrca.control.teaching import TeachingOutcome, run_teaching
from hrca.devices import ForceTorqueSensor, Robot, RobotState, StepSignal, Wrench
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
) -> DemonstrationWriter:
    """The demonstration file of one teaching run, described the same way by every writer:
    with the KTC its gains and its control frame, in the native teach mode the drive train's
    model as the gains; the sensor's frame and `T_tool_sensor` from `sensor`."""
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
        overwrite=True,
    )


def record_with_pedal(
    robot: Robot,
    sensor: ForceTorqueSensor,
    pedal: StepSignal,
    controller: AdmittanceController,
    out: Path,
    robot_name: str,
    holes: Sequence[Pose] = (),
    start_timeout: float = 120.0,
    max_duration: float = 300.0,
) -> TeachingOutcome:
    """Wait (up to `start_timeout` [s]) for a pedal press with no one touching the tool, tare
    there, then teach until the next press (or a stop, or `max_duration` [s]); recorded to
    `out` (HDF5), with the two presses as events. `holes` are the holes found before teaching
    (T_base_hole): the one nearest the tool's tip at the end is stored as the demonstrated
    hole. The devices must be connected.

    Raises
    ------
    HrcaError
        If the pedal is not pressed within `start_timeout`.
    """
    if pedal.wait(start_timeout) is None:
        raise HrcaError(f"no pedal press within {start_timeout:.0f} s: teaching not started")
    state = robot.state()
    controller.tare(sensor.read().as_array(), state.tool)
    with open_demonstration(out, robot_name, sensor, controller) as writer:
        writer.event(state.time, "pedal")

        def on_cycle(state: RobotState, wrench: Wrench, step: KTCStep) -> bool:
            writer.append(
                state.time,
                state.tool,
                state.joints,
                wrench.as_array(),
                step.wrench,
                step.command,
            )
            press = pedal.poll()
            if press is not None:
                writer.event(press.time, "pedal")
            return press is not None

        outcome = run_teaching(robot, sensor, controller, on_cycle, max_duration)
        end = robot.state()
        if outcome.stop is not Stop.NONE:
            writer.event(end.time, f"stop:{outcome.stop.name}")
        if holes:
            tip = end.tool.position
            writer.set_hole(min(holes, key=lambda h: float(np.linalg.norm(h.position - tip))))
    return outcome
