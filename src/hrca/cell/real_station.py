"""A real cell of a cell file as an operator station's cell: its devices connected for each
session and closed after it (between sessions no robot link is open, and the robot holds
under its own controller); the holes looked for before teaching with only the camera
connected, as `hrca.cell.real` does."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from hrca.assembly.skill import Skill
from hrca.assembly.task import TaskSettings
from hrca.cell.assembly import AssemblySession
from hrca.cell.calibration import session_calibration
from hrca.cell.config import CellConfig
from hrca.cell.devices import Wrap, build_controller, build_devices
from hrca.cell.events import EventBus
from hrca.cell.real import holes_before_teaching, robot_name
from hrca.cell.station_cell import AssemblyRun, StationCell
from hrca.cell.teaching import TeachingSession
from hrca.control.teaching import TeachingOutcome
from hrca.devices import RGBDFrame
from hrca.errors import HrcaError
from hrca.sim.arm_kinematics import ArmKinematics
from hrca.sim.cell import SimCell
from hrca.vision.pipeline import Detector

if TYPE_CHECKING:
    from hrca.cell.rerun_record import RerunRecorder


class RealStationCell(StationCell):
    """The cell of `config`, driven by its real drivers.

    Parameters
    ----------
    config : CellConfig
        The cell file, loaded.
    detector : Detector, optional
        Finds the holes before teaching (where the cell has a camera).
    """

    def __init__(self, config: CellConfig, detector: Detector | None = None) -> None:
        self.config, self.detector = config, detector
        self.name = str(config.path)
        self._kinematics: ArmKinematics | None = None

    def teach(self, wrap: Wrap, out: Path, events: EventBus) -> TeachingOutcome:
        tool, calibration = session_calibration(self.config)  # the cell file's, else calibrated
        devices = build_devices(self.config)
        if devices.pedal is None:
            raise HrcaError(f"{self.config.path}: teaching on the cell needs a [pedal]")
        holes = []
        if self.detector is not None:
            holes = holes_before_teaching(devices, self.detector, events)
        devices = replace(devices, camera=None)  # done with the camera: not connected again
        c = self.config
        controller = build_controller(devices, c.ktc, c.safety, tool)
        with devices:
            session = TeachingSession(
                wrap(devices), controller, out, robot_name(c), events, calibration=calibration
            )
            return session.run(holes)

    def assemble(
        self,
        wrap: Wrap,
        skill: Skill,
        detector: Detector,
        hole: int | None,
        events: EventBus,
        settings: TaskSettings | None = None,
    ) -> AssemblyRun:
        devices = build_devices(self.config)
        with devices:
            session = AssemblySession(wrap(devices), detector, skill, settings, events)
            outcome = session.run(hole, np.random.default_rng())
        return AssemblyRun(outcome, None, {"cell": str(self.config.path)})

    def look(self) -> RGBDFrame:
        devices = build_devices(self.config)
        if devices.camera is None:
            raise HrcaError(f"{self.config.path} has no [camera]")
        with devices.camera:
            return devices.camera.capture()

    def recorder(self, path: Path, name: str, events: EventBus) -> RerunRecorder:
        from hrca.cell.rerun_record import RerunRecorder  # rerun-sdk: only where recording

        sensor = self.config.device("force_torque")
        T_tool_sensor = getattr(sensor, "T_tool_sensor", None)
        return RerunRecorder(path, name, T_tool_sensor=T_tool_sensor).attach(events)

    def link_positions(self, joints: NDArray) -> NDArray:
        """Through the twin's model of the arm (the same kinematics as the real one's)."""
        if self._kinematics is None:
            self._kinematics = ArmKinematics(SimCell.from_seed(0).model)
        return self._kinematics.joint_origins(joints)
