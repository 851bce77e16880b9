"""The cell file's ``[camera]`` table for an Intel RealSense, live or a recording played back
(kind ``"realsense"``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Self

from hrca.devices import Clock, Device
from hrca.devices.config import DeviceConfig, register
from hrca.devices.config_table import ConfigTable
from hrca.geometry import Pose
from hrca.hardware.realsense import RealSenseCamera


@register
@dataclass(frozen=True)
class RealSenseConfig(DeviceConfig):
    """A RealSense camera.

    Parameters
    ----------
    serial : str, optional
        The camera's serial number (or a `recording`, not both).
    recording : pathlib.Path, optional
        A recording to play back (relative paths are relative to the cell file).
    fps : int
        Frame rate [Hz].
    T_base_camera : Pose
        The colour optical frame in the robot base frame (the extrinsic calibration).
    """

    ROLE = "camera"
    KIND = "realsense"

    serial: str | None
    recording: Path | None
    fps: int
    T_base_camera: Pose

    @classmethod
    def from_table(cls, table: ConfigTable) -> Self:
        """Read ``[camera]`` (see configs/cell.example.toml)."""
        serial = table.text("serial", None)
        recording = table.text("recording", None)
        if (serial is None) == (recording is None):
            raise table.error(
                "serial", "either serial or recording (not both)", [serial, recording]
            )
        if recording is not None:
            recording = Path(recording)
            if not recording.is_absolute():
                recording = Path(table.file).parent / recording
        return cls(
            serial=serial,
            recording=recording,
            fps=table.integer("fps", 30, 1, 300),
            T_base_camera=table.pose("T_base_camera"),
        )

    def describe(self) -> str:
        """One line naming the camera."""
        return f"RealSense {self.serial or self.recording}"

    def build(self, clock: Clock, built: Mapping[str, Device]) -> RealSenseCamera:
        """The camera, not yet connected."""
        return RealSenseCamera(
            self.serial, self.recording, self.fps, self.T_base_camera, clock=clock
        )
