"""A RealSense recording written without a camera (`rs.software_device` and `rs.recorder`,
pyrealsense2): colour (RGB8) and depth (Z16) streams at 640 × 480 and 30 Hz with the same
pinhole intrinsics, no distortion and identity extrinsics between them, as the RealSense
driver (`hrca.hardware.realsense`, ``recording =`` in the cell file) plays back; and the
twin's camera frames written that way."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from hrca.devices import RGBDFrame
from hrca.errors import DeviceError, InvalidInputError

#: Image size of the recording [px].
WIDTH, HEIGHT = 640, 480
#: Depth unit of the recording [m].
DEPTH_UNITS = 0.001


def record(path: Path, frames, intrinsics: tuple[float, float, float, float]) -> None:
    """Write `frames` to a recording at `path` (.db3).

    Parameters
    ----------
    path : pathlib.Path
        The recording to write.
    frames : sequence of (ndarray (H, W, 3) uint8 RGB, ndarray (H, W) uint16, float)
        Colour, depth [`DEPTH_UNITS`] and time stamp [ms] of each frame.
    intrinsics : tuple of float, (4,)
        fx, fy, cx, cy [px] of both streams.

    Raises
    ------
    DeviceError
        If pyrealsense2 is missing (install hrca[realsense]).
    """
    try:
        import pyrealsense2 as rs
    except ImportError as error:
        raise DeviceError(f"writing a RealSense recording needs pyrealsense2 ({error})") from error

    device = rs.software_device()
    depth_sensor = device.add_sensor("Depth")
    colour_sensor = device.add_sensor("Color")
    fx, fy, cx, cy = intrinsics
    intrinsics = rs.intrinsics()
    intrinsics.width, intrinsics.height = WIDTH, HEIGHT
    intrinsics.fx, intrinsics.fy, intrinsics.ppx, intrinsics.ppy = fx, fy, cx, cy
    intrinsics.model = rs.distortion.brown_conrady
    intrinsics.coeffs = [0.0] * 5
    profiles = []
    for sensor, kind, uid, bpp, fmt in (
        (depth_sensor, rs.stream.depth, 0, 2, rs.format.z16),
        (colour_sensor, rs.stream.color, 1, 3, rs.format.rgb8),
    ):
        stream = rs.video_stream()
        stream.type, stream.index, stream.uid = kind, 0, uid
        stream.width, stream.height, stream.fps = WIDTH, HEIGHT, 30
        stream.bpp, stream.fmt, stream.intrinsics = bpp, fmt, intrinsics
        profiles.append(sensor.add_video_stream(stream))
    depth_sensor.add_read_only_option(rs.option.depth_units, DEPTH_UNITS)
    identity = rs.extrinsics()
    identity.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    identity.translation = [0.0, 0.0, 0.0]
    profiles[0].register_extrinsics_to(profiles[1], identity)
    device.create_matcher(rs.matchers.dlr_c)
    recorder = rs.recorder(str(path), device)
    queue = rs.frame_queue(64)
    for sensor, profile in zip((depth_sensor, colour_sensor), profiles, strict=True):
        sensor.open(profile)
        sensor.start(queue)
    for number, (colour, depth, stamp) in enumerate(frames):
        for sensor, profile, image, bpp in (
            (depth_sensor, profiles[0], depth, 2),
            (colour_sensor, profiles[1], colour, 3),
        ):
            frame = rs.software_video_frame()
            frame.pixels = image.tobytes()
            frame.stride, frame.bpp = WIDTH * bpp, bpp
            frame.timestamp, frame.frame_number = stamp, number
            frame.domain = rs.timestamp_domain.hardware_clock
            frame.profile = profile.as_video_stream_profile()
            sensor.on_video_frame(frame)
        time.sleep(0.02)
    for sensor in (depth_sensor, colour_sensor):
        sensor.stop()
        sensor.close()
    del recorder  # the recording is written out when the recorder goes


def record_twin_frame(path: Path, frame: RGBDFrame, n_frames: int = 8) -> None:
    """Write `n_frames` copies of the twin's `frame` (colour, metric depth, 640 × 480) to a
    recording at `path`, 1/30 s apart from 1 s on.

    Raises
    ------
    InvalidInputError
        If the frame is not 640 × 480.
    """
    if frame.color.shape[:2] != (HEIGHT, WIDTH):
        raise InvalidInputError(
            f"a recording frame must be {WIDTH} × {HEIGHT}, got {frame.color.shape[1]} × "
            f"{frame.color.shape[0]}"
        )
    k = frame.intrinsics
    depth = np.rint(np.nan_to_num(frame.depth, nan=0.0) / DEPTH_UNITS).astype(np.uint16)
    stamps = [1000.0 + i * 1000.0 / 30.0 for i in range(n_frames)]
    record(path, [(frame.color, depth, t) for t in stamps], (k.fx, k.fy, k.cx, k.cy))
