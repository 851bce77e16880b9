"""Synthetic episodes for tests and examples: a demonstration file of a smooth motion (a hole
pose, pedal and step events) and its camera recording (gradient images with a moving square).

The motion and the images are functions of time, so a reader can check what it gets back
against `synthetic_pose` and `synthetic_image` without the files.
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray

from hrca.devices import CameraIntrinsics
from hrca.episodes.camera_recording import CameraRecordingWriter, camera_path
from hrca.geometry import Pose, quat_exp, quat_multiply
from hrca.recording import DemonstrationWriter

#: The control period of the synthetic demonstrations [s].
PERIOD: Final = 0.0035
#: The synthetic camera: a 64 × 48 pinhole image.
INTRINSICS: Final = CameraIntrinsics(width=64, height=48, fx=60.0, fy=60.0, cx=31.5, cy=23.5)
T_BASE_CAMERA: Final = Pose([0.4, 0.0, 0.9], [0.0, 1.0, 0.0, 0.0])
_START: Final = np.array([0.40, 0.05, 0.30])
_Q_DOWN: Final = np.array([0.0, 1.0, 0.0, 0.0])  # the tool pointing down (w, x, y, z)


def synthetic_pose(t: NDArray, duration: float, seed: int = 0) -> tuple[NDArray, NDArray]:
    """Positions (N, 3) [m] and quaternions (N, 4) (w, x, y, z) of the motion at times (N,)."""
    s = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)
    phase = 0.3 * seed
    positions = _START + np.stack(
        (
            0.05 * np.sin(np.pi * s + phase) - 0.05 * np.sin(phase),
            0.03 * (1 - np.cos(np.pi * s)),
            -0.04 * s,
        ),
        axis=-1,
    )
    rotation = np.stack((0.1 * np.sin(np.pi * s), 0.05 * s, 0.3 * s), axis=-1)  # rotation vector/2
    return positions, quat_multiply(_Q_DOWN, quat_exp(rotation))


def synthetic_image(t: float, height: int = 48, width: int = 64) -> NDArray:
    """A (H, W, 3) uint8 RGB gradient with a bright 10-px square moving right at 20 px/s."""
    v, u = np.mgrid[0:height, 0:width]
    image = np.stack((4 * u, 5 * v, np.full_like(u, 60 + int(40 * t) % 100)), axis=-1).clip(0, 255)
    left = round(4 + 20 * t) % max(width - 10, 1)
    image[18:28, left : left + 10] = (250, 250, 40)
    return image.astype(np.uint8)


def synthetic_depth(t: float, height: int = 48, width: int = 64) -> NDArray:
    """A (H, W) float32 depth image [m]: a plane at 0.9 m, the square's rows at 0.85 m."""
    depth = np.full((height, width), 0.9, dtype=np.float32)
    depth[18:28] = 0.85
    return depth


def write_synthetic_episode(
    folder: str | Path,
    name: str = "take_001",
    *,
    duration: float = 1.0,
    seed: int = 0,
    camera_rate: float | None = 4.0,
    camera_delay: float = 0.05,
    depth: bool = True,
    complete: bool = True,
) -> tuple[Path, Path | None]:
    """Write ``folder/NAME.h5`` (a demonstration of `duration` [s] at `PERIOD`, with slightly
    jittered times) and, if `camera_rate` [Hz], ``NAME.camera.h5`` (frames from `camera_delay`
    [s] on); returns their paths (the demonstration's partial file where not `complete`)."""
    folder = Path(folder)
    rng = np.random.default_rng(seed)
    n = round(duration / PERIOD) + 1
    times = np.arange(n) * PERIOD + rng.uniform(-0.0003, 0.0003, n) * (np.arange(n) > 0)
    times[-1] = duration
    positions, quaternions = synthetic_pose(times, duration, seed)
    s = times / duration
    joints = np.stack([0.1 * (k + 1) * np.sin(np.pi * s) + 0.2 * k for k in range(6)], axis=1)
    wrench_raw = np.stack([np.sin(2 * np.pi * s + k) * (k + 1) for k in range(6)], axis=1)
    wrench_control = wrench_raw - wrench_raw[0]
    demo = folder / f"{name}.h5"
    writer = DemonstrationWriter(
        demo,
        robot="MELFA RV-5AS-D (synthetic)",
        controller="ktc",
        gains={"stiffness": np.full(6, 100.0)},
        T_tool_sensor=Pose([0.0, 0.0, 0.05]),
        sensor_frame="ft_sensor",
        T_base_hole=Pose(positions[-1] - [0.0, 0.0, 0.01], _Q_DOWN),
        overwrite=True,
    )
    for i in range(n):
        tool = Pose(positions[i], quaternions[i])
        commanded = Pose(positions[i] + [0.0, 0.0, 0.001], quaternions[i])
        writer.append(times[i], tool, joints[i], wrench_raw[i], wrench_control[i], commanded)
        if i == 0:
            writer.event(times[i], "pedal")
        if i == n // 2:
            writer.event(times[i], "insert")
    writer.event(times[-1], "stop:pedal")
    camera = None
    if camera_rate is not None:
        camera = camera_path(demo)
        with CameraRecordingWriter(camera, INTRINSICS, T_BASE_CAMERA, overwrite=True) as frames:
            for t in np.arange(camera_delay, duration, 1.0 / camera_rate):
                frames.add(
                    float(t),
                    synthetic_image(float(t)),
                    synthetic_depth(float(t)) if depth else None,
                )
    if complete:
        writer.close()
        return demo, camera
    writer.abandon()
    return writer.partial_path, camera


__all__ = [
    "INTRINSICS",
    "PERIOD",
    "T_BASE_CAMERA",
    "synthetic_depth",
    "synthetic_image",
    "synthetic_pose",
    "write_synthetic_episode",
]
