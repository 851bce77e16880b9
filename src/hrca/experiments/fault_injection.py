"""Faults injected between a session and the twin's devices, one per run: the F/T sensor's
readings going stale, NaN, saturated, a 200 N spike, a bias jump or the stream gone; the
camera delivering no frame, a frame without depth, depth holes over the bar, or a moved
extrinsic; the pedal bouncing or pressed twice. A fault is armed (`arm`) at a time on the
cell clock, e.g. some time into the insertion, and acts from then on.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hrca.cell.devices import CellDevices
from hrca.devices import (
    Clock,
    ForceTorqueSensor,
    RGBDCamera,
    RGBDFrame,
    StepEvent,
    StepSignal,
    Wrench,
)
from hrca.errors import DeviceError, InvalidInputError
from hrca.geometry import Pose

#: The device faults and what each does once armed.
FAULTS = {
    "ft_stale": "the F/T reading stops changing: the same sample, its old time, every read",
    "ft_nan": "the F/T readings are NaN",
    "ft_saturated": "the F/T readings are flagged saturated",
    "ft_spike": "one F/T reading of +200 N along the sensor's z",
    "ft_bias_jump": "every F/T reading 15 N off along the sensor's z from then on",
    "ft_gone": "the F/T stream stops: every read fails",
    "camera_no_frame": "the camera delivers no frame",
    "camera_no_depth": "frames without depth (all invalid)",
    "camera_depth_holes": "depth invalid in every other 8 px square over the bar and its holes",
    "camera_moved": "the camera moved 10 mm and 1° since its calibration",
    "pedal_bounce": "every press bounces: two more presses within 20 ms",
    "pedal_twice": "every press is followed by a second one 0.3 s later",
}
SPIKE = 200.0  # [N]
BIAS = 15.0  # [N]


@dataclass
class Arming:
    """When a fault acts: from `time` [s] on the cell clock (None: not yet)."""

    time: float | None = None

    def on(self, now: float) -> bool:
        """Whether the fault acts at `now` [s]."""
        return self.time is not None and now >= self.time


class FaultyForceTorque(ForceTorqueSensor):
    """`sensor` with an F/T fault (``ft_*`` of `FAULTS`) from `arming`."""

    def __init__(self, sensor: ForceTorqueSensor, fault: str, arming: Arming) -> None:
        self.sensor, self.fault, self.arming = sensor, fault, arming
        self._frozen: Wrench | None = None
        self._spiked = False

    @property
    def rate(self) -> float:
        return self.sensor.rate

    @property
    def T_tool_sensor(self) -> Pose:
        return self.sensor.T_tool_sensor

    def connect(self) -> None:
        self.sensor.connect()

    def close(self) -> None:
        self.sensor.close()

    def tare(self, n_samples: int = 50) -> Wrench:
        return self.sensor.tare(n_samples)

    def read(self) -> Wrench:
        """The sensor's reading, faulty once armed.

        Raises
        ------
        DeviceError
            With ``ft_gone``, once armed.
        """
        wrench = self.sensor.read()
        if not self.arming.on(wrench.time):
            return wrench
        fault, z = self.fault, np.array([0.0, 0.0, 1.0])
        if fault == "ft_stale":
            self._frozen = self._frozen or wrench
            return self._frozen
        if fault == "ft_nan":
            return replace(wrench, force=np.full(3, np.nan), torque=np.full(3, np.nan))
        if fault == "ft_saturated":
            return replace(wrench, saturated=True)
        if fault == "ft_spike":
            if self._spiked:
                return wrench
            self._spiked = True
            return replace(wrench, force=wrench.force + SPIKE * z)
        if fault == "ft_bias_jump":
            return replace(wrench, force=wrench.force + BIAS * z)
        if fault == "ft_gone":
            raise DeviceError("the F/T stream stopped: no reading for this cycle")
        raise InvalidInputError(f"not an F/T fault: {fault!r}")


class FaultyCamera(RGBDCamera):
    """`camera` with a camera fault (``camera_*`` of `FAULTS`) from `arming`; `bar_mask`
    gives the pixels of the bar in a frame (the twin's segmentation)."""

    def __init__(self, camera: RGBDCamera, fault: str, arming: Arming, bar_mask) -> None:
        self.camera, self.fault, self.arming, self.bar_mask = camera, fault, arming, bar_mask

    @property
    def intrinsics(self):
        return self.camera.intrinsics

    def connect(self) -> None:
        self.camera.connect()

    def close(self) -> None:
        self.camera.close()

    def capture(self) -> RGBDFrame:
        """The camera's frame, faulty once armed.

        Raises
        ------
        DeviceError
            With ``camera_no_frame``, once armed.
        """
        frame = self.camera.capture()
        if not self.arming.on(frame.time):
            return frame
        fault = self.fault
        if fault == "camera_no_frame":
            raise DeviceError("the camera delivered no frame within its timeout")
        if fault == "camera_no_depth":
            return replace(frame, depth=np.zeros_like(frame.depth))
        if fault == "camera_depth_holes":
            depth = frame.depth.copy()
            depth[self.bar_mask(frame)] = 0.0
            return replace(frame, depth=depth)
        if fault == "camera_moved":
            half = np.radians(0.5)  # 1° about the optical axis
            moved = Pose([0.010, 0.0, 0.0], [np.cos(half), 0.0, 0.0, np.sin(half)])
            assert frame.T_base_camera is not None
            return replace(frame, T_base_camera=frame.T_base_camera @ moved)
        raise InvalidInputError(f"not a camera fault: {fault!r}")


class FaultyPedal(StepSignal):
    """`pedal` with a pedal fault (``pedal_*`` of `FAULTS`) from `arming`: the extra presses
    come as the switch would send them, after the real one, when `clock` reaches them."""

    def __init__(self, pedal: StepSignal, fault: str, arming: Arming, clock: Clock) -> None:
        self.pedal, self.fault, self.arming, self.clock = pedal, fault, arming, clock
        self._extra: list[StepEvent] = []
        if fault not in ("pedal_bounce", "pedal_twice"):
            raise InvalidInputError(f"not a pedal fault: {fault!r}")

    def connect(self) -> None:
        self.pedal.connect()

    def close(self) -> None:
        self.pedal.close()

    def _echo(self, event: StepEvent) -> None:
        if not self.arming.on(event.time):
            return
        later = (0.008, 0.017) if self.fault == "pedal_bounce" else (0.3,)
        self._extra += [StepEvent(event.time + dt) for dt in later]

    def _due(self, now: float) -> StepEvent | None:
        if self._extra and self._extra[0].time <= now:
            return self._extra.pop(0)
        return None

    def poll(self) -> StepEvent | None:
        event = self.pedal.poll()
        if event is not None:
            self._echo(event)
            return event
        return self._due(self.clock.now())

    def wait(self, timeout: float) -> StepEvent | None:
        event = self._due(self.clock.now())
        if event is not None:
            return event
        event = self.pedal.wait(timeout)
        if event is not None:
            self._echo(event)
        return event


def inject(devices: CellDevices, fault: str, arming: Arming, bar_mask=None) -> CellDevices:
    """`devices` with `fault` (a key of `FAULTS`) between them and the session.

    Raises
    ------
    InvalidInputError
        If `fault` is not one of `FAULTS`.
    """
    if fault not in FAULTS:
        raise InvalidInputError(f"fault must be one of {sorted(FAULTS)}, got {fault!r}")
    if fault.startswith("ft_"):
        return replace(devices, sensor=FaultyForceTorque(devices.sensor, fault, arming))
    if fault.startswith("camera_"):
        assert devices.camera is not None
        camera = FaultyCamera(devices.camera, fault, arming, bar_mask)
        return replace(devices, camera=camera)
    assert devices.pedal is not None
    return replace(devices, pedal=FaultyPedal(devices.pedal, fault, arming, devices.clock))
