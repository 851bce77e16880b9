"""A synthetic RealSense recording made with `rs.software_device` and `rs.recorder`: colour
and depth streams at 640 × 480 with the same intrinsics and identity extrinsics."""

import time
from pathlib import Path

import numpy as np

WIDTH, HEIGHT = 640, 480
FX, FY, CX, CY = 600.0, 605.0, 321.5, 239.5
DEPTH_UNITS = 0.001


def synthetic_frames(n: int) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """n (colour (H, W, 3) uint8 RGB, depth (H, W) uint16 [depth units], time [ms])."""
    frames = []
    for i in range(n):
        colour = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
        colour[..., 0] = 40 * (i + 1)
        colour[100:200, 150 + 20 * i : 250 + 20 * i, 1] = 200
        colour[300:, :, 2] = 90
        depth = np.full((HEIGHT, WIDTH), 600 + 50 * i, np.uint16)
        depth[:, :40] = 0  # invalid
        depth[200:280, 300:380] = 450 + 50 * i  # a nearer box
        frames.append((colour, depth, 1000.0 + i * 1000.0 / 30.0))
    return frames


def record(path: Path, frames, intrinsics=(FX, FY, CX, CY)) -> None:
    """Write `frames` (see `synthetic_frames`) to a recording at `path` (.db3), colour and
    depth with the pinhole `intrinsics` (fx, fy, cx, cy) [px] and no distortion."""
    import pyrealsense2 as rs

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
