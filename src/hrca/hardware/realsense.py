"""An Intel RealSense (the paper's D435) as an `RGBDCamera`, live or played back from a
recording, through `pyrealsense2` (optional: ``pip install hrca[realsense]``; it needs
Debian's libusb-1.0-0).

Colour (RGB, 8 bit) and depth at 640 × 480; depth is aligned to colour by the SDK
(`rs.align`), turned into metres by the sensor's depth scale (float32, 0 where invalid);
intrinsics are the colour stream's. A recording (``.db3`` from librealsense ≥ 2.56, ``.bag``
from older ones) plays back not in real time, set before the pipeline starts: every recorded
frame is delivered, however slowly it is read. A frame set that lacks colour or depth, or
whose colour and depth are more than half a frame apart (the SDK's frame matching pairs them
so now and then), is skipped and counted (`statistics`).

Times: a live frame is stamped with the hrca clock when it arrives; a played-back frame with
its recorded timestamp [s].
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from hrca.devices import CameraIntrinsics, Clock, RGBDCamera, RGBDFrame
from hrca.errors import DeviceError
from hrca.geometry import Pose
from hrca.hardware.clock import WallClock
from hrca.validation import positive_float

logger = logging.getLogger(__name__)

WIDTH, HEIGHT = 640, 480


@dataclass(frozen=True)
class CaptureStatistics:
    """Frame sets since `connect`: delivered as frames, and skipped.

    Parameters
    ----------
    delivered : int
        Frame sets delivered as frames.
    incomplete : int
        Skipped: colour or depth was missing.
    unmatched : int
        Skipped: their times were more than half a frame apart.
    repeated : int
        Skipped: the colour frame was not newer than the last one delivered.
    """

    delivered: int = 0
    incomplete: int = 0
    unmatched: int = 0
    repeated: int = 0


def _import_realsense() -> ModuleType:
    try:
        import pyrealsense2
    except ImportError as error:
        raise DeviceError(
            f"the RealSense camera needs pyrealsense2 ({error}); install hrca[realsense], "
            "and on Debian libusb-1.0-0"
        ) from error
    return pyrealsense2


class RealSenseCamera(RGBDCamera):
    """A RealSense camera, or the playback of a recording.

    Parameters
    ----------
    serial : str, optional
        Serial number of the camera to open (any camera if None and no recording).
    recording : str or pathlib.Path, optional
        A recorded file to play back instead of a camera.
    fps : int
        Frame rate of a live camera [Hz].
    T_base_camera : Pose, optional
        Colour optical frame in the robot base frame (the extrinsic calibration).
    timeout : float
        How long `capture` waits for a frame [s].
    clock : Clock, optional
        Stamps live frames.
    """

    def __init__(
        self,
        serial: str | None = None,
        recording: str | Path | None = None,
        fps: int = 30,
        T_base_camera: Pose | None = None,
        timeout: float = 2.0,
        clock: Clock | None = None,
    ) -> None:
        self.serial = serial
        self.recording = None if recording is None else Path(recording)
        self.fps = int(fps)
        self.T_base_camera = T_base_camera
        self.timeout = positive_float("timeout", timeout)
        self.clock = clock or WallClock()
        self._pipeline: Any = None
        self._align: Any = None
        self._intrinsics: CameraIntrinsics | None = None
        self.depth_scale = 0.0
        self._last_time = -np.inf
        self._counts = dict.fromkeys(("delivered", "incomplete", "unmatched", "repeated"), 0)

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Intrinsics of the colour image and the aligned depth (after `connect`)."""
        if self._intrinsics is None:
            raise DeviceError("the RealSense camera is not connected; call connect() first")
        return self._intrinsics

    def connect(self) -> None:
        """Start the camera (or the playback) with colour and depth streams.

        Raises
        ------
        DeviceError
            If pyrealsense2 is missing, the recording does not exist, or the device does not
            start or lacks a depth sensor.
        """
        if self._pipeline is not None:
            return
        rs = _import_realsense()
        config = rs.config()
        if self.recording is not None:
            if not self.recording.is_file():
                raise DeviceError(f"RealSense recording {self.recording} does not exist")
            config.enable_device_from_file(str(self.recording), repeat_playback=False)
            config.enable_stream(rs.stream.depth)
            config.enable_stream(rs.stream.color)
        else:
            if self.serial is not None:
                config.enable_device(self.serial)
            config.enable_stream(rs.stream.depth, WIDTH, HEIGHT, rs.format.z16, self.fps)
            config.enable_stream(rs.stream.color, WIDTH, HEIGHT, rs.format.rgb8, self.fps)
        pipeline = rs.pipeline()
        try:
            if self.recording is not None:
                # Not in real time before it starts: a playback started in real time runs on
                # while this process is busy, and frames it played are not played again.
                resolved = config.resolve(rs.pipeline_wrapper(pipeline))
                resolved.get_device().as_playback().set_real_time(False)
            profile = pipeline.start(config)
        except RuntimeError as error:
            source = self.recording or f"camera {self.serial or '(any)'}"
            raise DeviceError(f"cannot start RealSense {source}: {error}") from error
        device = profile.get_device()
        try:
            self.depth_scale = float(device.first_depth_sensor().get_depth_scale())
            colour = profile.get_stream(rs.stream.color).as_video_stream_profile()
            k = colour.get_intrinsics()
        except RuntimeError as error:
            pipeline.stop()
            raise DeviceError(f"the RealSense device is not usable: {error}") from error
        self._intrinsics = CameraIntrinsics(
            k.width, k.height, k.fx, k.fy, k.ppx, k.ppy, tuple(float(c) for c in k.coeffs)
        )
        self._align = rs.align(rs.stream.color)
        self._pipeline = pipeline
        self._rs = rs
        self._last_time = -np.inf
        self._counts = dict.fromkeys(self._counts, 0)
        logger.info("RealSense %s started", self.recording or self.serial or "camera")

    def close(self) -> None:
        """Stop the camera or the playback."""
        if self._pipeline is not None:
            self._pipeline.stop()
            self._pipeline = None

    def statistics(self) -> CaptureStatistics:
        """Frame sets delivered and skipped since `connect`."""
        return CaptureStatistics(**self._counts)

    def capture(self) -> RGBDFrame:
        """The next frame: colour and depth aligned to it.

        Returns
        -------
        RGBDFrame
            Colour (480, 640, 3) uint8 RGB, depth (480, 640) float32 [m] aligned to colour.

        Raises
        ------
        DeviceError
            If no frame comes within `timeout` (or the recording has ended).
        """
        if self._pipeline is None:
            raise DeviceError("the RealSense camera is not connected; call connect() first")
        rs = self._rs
        half_frame_ms = 500.0 / self.fps
        while True:
            ok, frames = self._pipeline.try_wait_for_frames(int(1e3 * self.timeout))
            if not ok:
                what = "the recording has no more frames" if self.recording else "no frame"
                raise DeviceError(f"RealSense: {what} within {self.timeout:g} s")
            aligned = self._align.process(frames)
            colour, depth = aligned.get_color_frame(), aligned.get_depth_frame()
            if not colour or not depth:
                skipped = "incomplete"
            elif abs(colour.get_timestamp() - depth.get_timestamp()) > half_frame_ms:
                skipped = "unmatched"
            elif colour.get_timestamp() <= self._last_time:
                skipped = "repeated"
            else:
                break
            self._counts[skipped] += 1
            logger.debug("RealSense: skipped a frame set (%s)", skipped)
        stamp = colour.get_timestamp()
        self._last_time = stamp
        self._counts["delivered"] += 1
        image = np.array(colour.get_data(), copy=True)
        kind = colour.get_profile().format()
        if kind == rs.format.bgr8:
            image = image[..., ::-1].copy()
        elif kind != rs.format.rgb8:
            raise DeviceError(f"RealSense colour format {kind} is not supported (rgb8, bgr8)")
        metres = np.asarray(depth.get_data(), dtype=np.float32) * np.float32(self.depth_scale)
        time = 1e-3 * stamp if self.recording is not None else self.clock.now()
        return RGBDFrame(image, metres, self.intrinsics, time, self.T_base_camera)
