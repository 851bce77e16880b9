"""Sessions on the real cell of a cell file: its devices built, the KTC compiled before any
link opens, connected in order, the session run, everything closed again."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from hrca.assembly.correction import CalibrationLearner
from hrca.assembly.skill import Skill
from hrca.assembly.task import TaskOutcome, TaskSettings
from hrca.cell.assembly import AssemblySession
from hrca.cell.calibration import session_calibration
from hrca.cell.config import CellConfig
from hrca.cell.devices import CellDevices, Wrap, build_controller, build_devices
from hrca.cell.events import EventBus, Message
from hrca.cell.scene_steps import SceneStepSettings
from hrca.cell.teaching import TeachingSession
from hrca.control.teaching import TeachingOutcome
from hrca.devices import Clock
from hrca.episodes.camera_recording import CameraRecordingWriter
from hrca.errors import HrcaError
from hrca.geometry import Pose
from hrca.vision.pipeline import Detector


def robot_name(config: CellConfig) -> str:
    robot = config.device("robot")
    return robot.describe() if robot is not None else "robot"


def holes_before_teaching(
    devices: CellDevices,
    detector: Detector,
    events: EventBus | None = None,
    camera_recording: Path | None = None,
) -> list[Pose]:
    """The holes (T_base_hole) the camera finds, with only the camera connected (no link is
    open while the detector runs); none where the cell has no camera. The frame is kept as
    the camera recording `camera_recording` where given."""
    if devices.camera is None:
        return []
    with devices.camera:
        frame = devices.camera.capture()
    if camera_recording is not None:
        if frame.T_base_camera is None:
            raise HrcaError("the camera's frame has no extrinsics (T_base_camera) to record")
        with CameraRecordingWriter(
            camera_recording, frame.intrinsics, frame.T_base_camera, overwrite=True
        ) as writer:
            writer.add(frame.time, frame.color, frame.depth)
    found = detector(frame)
    holes = [h.T_base_hole for h in found.holes if h.T_base_hole is not None]
    if events is not None:
        text = f"{len(holes)} holes found before teaching"
        events.publish(Message(devices.clock.now(), "info", text))
    return holes


def teach_on_cell(
    config: CellConfig,
    out: Path,
    detector: Detector | None = None,
    events: EventBus | None = None,
    clock: Clock | None = None,
    camera_recording: Path | None = None,
) -> TeachingOutcome:
    """One demonstration on the cell of `config`, recorded to `out`: the holes found first
    (with `detector`, where the cell has a camera; its frame kept as `camera_recording`
    where given), then pedal to start (hands off) and pedal to end (`TeachingSession`). The
    tool's load is the cell file's, else the one calibrated for the tool
    (`hrca.cell.calibration.session_tool`).

    Raises
    ------
    HrcaError
        If the cell has no pedal or no tool load, a device fails, or the pedal is not
        pressed in time.
    """
    tool, calibration = session_calibration(config)
    devices = build_devices(config, clock)
    if devices.pedal is None:
        raise HrcaError(f"{config.path}: teaching on the cell needs a [pedal]")
    controller = build_controller(devices, config.ktc, config.safety, tool)
    session = TeachingSession(
        devices, controller, out, robot_name(config), events, calibration=calibration
    )
    holes = (
        []
        if detector is None
        else holes_before_teaching(devices, detector, session.events, camera_recording)
    )
    with replace(devices, camera=None):  # done with the camera: not connected again
        return session.run(holes)


def assemble_on_cell(
    config: CellConfig,
    skill: Skill,
    detector: Detector,
    hole: int | None = None,
    settings: TaskSettings | None = None,
    events: EventBus | None = None,
    clock: Clock | None = None,
    learner: CalibrationLearner | None = None,
    scene_steps: SceneStepSettings | None = None,
    wrap: Wrap | None = None,
) -> TaskOutcome:
    """One assembly on the cell of `config` (`AssemblySession`): pedal, localise, insert,
    hold, release; the target `hole`, or one of those found (None); `learner` corrects the
    camera by what earlier searches found, and learns from this run's. With `scene_steps`
    the cell sees the steps for itself (the pedal overriding) and a hand in the insertion
    zone stops the robot (`hrca.cell.scene_steps`). `wrap` puts something between the
    session and the devices (e.g. a command monitor); the devices themselves are connected.

    Raises
    ------
    HrcaError
        If the cell lacks a camera or a pedal, or a device cannot be connected.
    """
    devices = build_devices(config, clock)
    session_devices = devices if wrap is None else wrap(devices)
    session = AssemblySession(
        session_devices, detector, skill, settings, events, learner, scene_steps
    )
    with devices:
        return session.run(hole, np.random.default_rng())
