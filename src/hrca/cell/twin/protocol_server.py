"""The MuJoCo twin serving the real cell's wire protocols on loopback, so that the real
drivers (``--backend melfa``) run against it: a MELFA controller in Mxt with the hand on its
I/O (`MxtTwinController`), a Net F/T streaming RDT (`RDTTwinSensor`), a RealSense recording
of the twin's camera, written at start (`record_twin_frame`), and the pedal's input events on
a socket (`PedalEventServer`), pressed by a scripted person (`ScriptedPerson`).

Everything is read from the cell file the drivers read: ports, controller, program
compliance, the F/T rate and counts, the hand's signals, the camera's recording path and
extrinsics, the pedal's port and key. The twin checks that what the file says of the cell's
geometry is the twin's (the camera's T_base_camera, the sensor's T_tool_sensor, within 1 mm
and 0.1°): a file that disagrees would make the drivers see another cell.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

import numpy as np

from hrca.cell.config import CellConfig
from hrca.cell.twin.mxt_controller import MxtTwinController
from hrca.cell.twin.pedal_server import PedalEventServer
from hrca.cell.twin.rdt_sensor import RDTTwinSensor
from hrca.cell.twin.realsense_recording import record_twin_frame
from hrca.cell.twin.scripted_person import Mode, ScriptedPerson
from hrca.cell.twin.twin_hand import TwinHand
from hrca.errors import DeviceError, FileFormatError
from hrca.geometry import Pose
from hrca.hardware.melfa_config import MelfaConfig
from hrca.hardware.melfa_hand_config import MelfaHandConfig
from hrca.hardware.netft_config import NetFTConfig
from hrca.hardware.realsense_config import RealSenseConfig
from hrca.hardware.socket_pedal_config import SocketPedalConfig
from hrca.randomness import Stream, stream
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.ft_sensor import ForceTorqueModel, SimForceTorqueSensor
from hrca.sim.robot import SimRobot

logger = logging.getLogger(__name__)

#: How far the cell file's geometry may be from the twin's: [m], [rad].
GEOMETRY_TOLERANCE = (0.001, np.radians(0.1))


@dataclass(frozen=True)
class Served:
    """What the twin serves: a protocol, its address and what it is."""

    what: str
    address: str
    detail: str


def _required(config: CellConfig, role: str, kind: type):
    device = config.device(role)
    if not isinstance(device, kind):
        given = "none" if device is None else type(device).KIND
        raise FileFormatError(
            f"{config.path}: the twin serves [{role}] of kind {kind.KIND!r}, the file has {given}"
        )
    return device


def _agrees(config: CellConfig, name: str, given: Pose, twin: Pose) -> None:
    distance, angle = given.distance(twin)
    if distance > GEOMETRY_TOLERANCE[0] or angle > GEOMETRY_TOLERANCE[1]:
        raise FileFormatError(
            f"{config.path}: {name} is {np.round(given.position, 4).tolist()} "
            f"{np.round(given.quaternion, 4).tolist()}, the twin's is "
            f"{np.round(twin.position, 4).tolist()} {np.round(twin.quaternion, 4).tolist()} "
            f"({1e3 * distance:.2f} mm, {np.degrees(angle):.3f}° apart)"
        )


class ProtocolTwin:
    """The twin of scene `seed` behind the wire protocols of the cell file `config`.

    Parameters
    ----------
    config : CellConfig
        The cell file the drivers read: a melfa robot, a netft sensor, a melfa_hand gripper,
        a realsense camera with a recording (optional) and a socket pedal, all on 127.0.0.1.
    seed : int
        The scene (bar placement), the sensor's and camera's noise and the person's draws.
    mode : Mode
        What the scripted person does: teach or assemble.

    Raises
    ------
    FileFormatError
        If the file lacks one of those devices or its geometry is not the twin's.
    DeviceError
        If a port cannot be bound.
    """

    def __init__(self, config: CellConfig, seed: int = 0, mode: Mode = Mode.ASSEMBLE) -> None:
        robot_config = _required(config, "robot", MelfaConfig)
        sensor_config = _required(config, "force_torque", NetFTConfig)
        hand_config = _required(config, "gripper", MelfaHandConfig)
        pedal_config = _required(config, "pedal", SocketPedalConfig)
        camera_config = config.device("camera")
        self.config = config
        self.lock = threading.Lock()
        self.cell = cell = SimCell.from_seed(seed)
        robot = SimRobot(cell, robot_config.controller.period)
        model = ForceTorqueModel(
            rate=sensor_config.rate,
            force_range=sensor_config.force_range,
            torque_range=sensor_config.torque_range,
        )
        sensor = SimForceTorqueSensor(cell, stream(seed, Stream.FT_NOISE), model)
        _agrees(
            config, "force_torque.T_tool_sensor", sensor_config.T_tool_sensor, sensor.T_tool_sensor
        )
        self.served: list[Served] = []
        if isinstance(camera_config, RealSenseConfig) and camera_config.recording is not None:
            with SimRGBDCamera(cell, stream(seed, Stream.CAMERA_NOISE)) as camera:
                frame = camera.capture()
            _agrees(
                config, "camera.T_base_camera", camera_config.T_base_camera, frame.T_base_camera
            )
            camera_config.recording.parent.mkdir(parents=True, exist_ok=True)
            record_twin_frame(camera_config.recording, frame)
            self.served.append(
                Served(
                    "RealSense recording",
                    str(camera_config.recording),
                    "8 frames of the twin's camera, 640 × 480",
                )
            )
        self.hand = TwinHand(cell, hand_config.signals)
        self.pedal = PedalEventServer(pedal_config.key, pedal_config.port)
        self.person = ScriptedPerson(cell, mode, self.pedal.press, seed)
        try:
            self._bind_robot_and_sensor(robot, sensor, robot_config, sensor_config, mode)
        except DeviceError:
            self.pedal.listener.close()
            raise
        self.robot, self.sensor = robot, sensor
        self.served = [
            Served(
                "Mxt (MELFA real-time control)",
                f"udp 127.0.0.1:{self.mxt.port}",
                f"{robot_config.controller.value}, {1e3 * robot.period:.1f} ms cycle",
            ),
            Served(
                "RDT (ATI Net F/T)", f"udp 127.0.0.1:{self.rdt.port}", f"{sensor_config.rate:g} Hz"
            ),
            Served(
                "pedal input events",
                f"tcp 127.0.0.1:{self.pedal.port}",
                f"key {pedal_config.key}, the scripted person ({mode.value})",
            ),
            *self.served,
        ]

    def _bind_robot_and_sensor(
        self,
        robot: SimRobot,
        sensor: SimForceTorqueSensor,
        robot_config: MelfaConfig,
        sensor_config: NetFTConfig,
        mode: Mode,
    ) -> None:
        """The Mxt controller and the RDT sensor on their ports (neither left bound if the
        other cannot be)."""
        self.mxt = MxtTwinController(
            robot,
            self.hand,
            self.lock,
            robot_config.port,
            robot_config.program_stiffness if mode is Mode.ASSEMBLE else None,
            after_cycle=self.person.tick,
            on_session=self.person.session_began,
        )
        try:
            self.rdt = RDTTwinSensor(
                sensor,
                self.lock,
                sensor_config.rate,
                sensor_config.counts_per_force,
                sensor_config.counts_per_torque,
                sensor_config.port,
            )
        except DeviceError:
            self.mxt.sock.close()
            raise

    def start(self) -> ProtocolTwin:
        """Start serving (threads); returns self."""
        self.pedal.start()
        self.rdt.start()
        self.mxt.start()
        return self

    def stop(self) -> None:
        """Stop serving (the arm holds)."""
        self.mxt.stop()
        self.rdt.stop()
        self.pedal.stop()

    def __enter__(self) -> ProtocolTwin:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()
