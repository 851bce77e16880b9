"""The input of every export (LeRobot, robomimic, MCAP): an `ExportEpisode` names a
demonstration file, its camera recording and its task; `load_episodes` checks and reads a
list of them, and `resample` puts one on a fixed-rate time grid.

Resampling: the grid starts at the demonstration's first sample and steps 1/fps up to the
first time at or past its last sample, M = ⌈(t_last − t_first)·fps⌉ + 1 samples; positions,
joints and wrenches are interpolated linearly, quaternions by slerp (`hrca.dmp.resampling`),
after their signs are made continuous (`hrca.geometry.quat_continuous`, so q and −q never
alternate); the last grid time (less than 1/fps past the last sample) holds the last sample.
So the first and the last resampled sample are the demonstration's first and last. The
camera frame of each grid time is the latest frame at or before it (before the first frame:
the first).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray

from hrca.dmp.resampling import resample as resample_linear
from hrca.dmp.resampling import resample_quaternions
from hrca.episodes.camera_recording import CameraRecording, read_camera_recording
from hrca.episodes.dataset import cut
from hrca.errors import HrcaError, InvalidInputError
from hrca.geometry import quat_continuous
from hrca.recording import Demonstration, read_demonstration
from hrca.validation import positive_float

#: Names of the state's dimensions: tool position [m], orientation (w, x, y, z), joints [rad].
STATE_NAMES: Final = ("x", "y", "z", "qw", "qx", "qy", "qz", "q1", "q2", "q3", "q4", "q5", "q6")
#: Names of a pose's dimensions: position [m], quaternion (w, x, y, z).
POSE_NAMES: Final = ("x", "y", "z", "qw", "qx", "qy", "qz")
#: Names of a wrench's dimensions [N, N·m].
WRENCH_NAMES: Final = ("fx", "fy", "fz", "tx", "ty", "tz")
#: Names of the joints [rad].
JOINT_NAMES: Final = ("q1", "q2", "q3", "q4", "q5", "q6")


@dataclass(frozen=True)
class ExportEpisode:
    """One episode of a dataset to export.

    Parameters
    ----------
    index : int
        The dataset's episode number (≥ 0).
    demonstration : Path
        An ``hrca.demonstration`` HDF5 file.
    camera : Path or None
        Its camera recording (`hrca.episodes.camera_recording`), if any.
    task : str
        What the episode does, e.g. ``"insert the bolt into the hole"``.
    success : bool or None
        Whether the insertion succeeded (None: not known).
    span : (float, float) or None
        The part exported, from and to [s, the demonstration's clock] (a trim); None: all.
    """

    index: int
    demonstration: Path
    camera: Path | None
    task: str
    success: bool | None = None
    span: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.index, bool) or not isinstance(self.index, int) or self.index < 0:
            raise InvalidInputError(f"episode index must be an integer ≥ 0, got {self.index!r}")
        if not isinstance(self.demonstration, (str, Path)):
            raise InvalidInputError(
                f"demonstration must be a path, got {type(self.demonstration).__name__}"
            )
        object.__setattr__(self, "demonstration", Path(self.demonstration))
        if self.camera is not None:
            if not isinstance(self.camera, (str, Path)):
                raise InvalidInputError(
                    f"camera must be a path or None, got {type(self.camera).__name__}"
                )
            object.__setattr__(self, "camera", Path(self.camera))
        if not isinstance(self.task, str) or not self.task.strip():
            raise InvalidInputError(f"task must be a non-empty string, got {self.task!r}")
        if self.success is not None and not isinstance(self.success, bool):
            raise InvalidInputError(f"success must be True, False or None, got {self.success!r}")


@dataclass(frozen=True, eq=False)
class LoadedEpisode:
    """An `ExportEpisode` with its files read."""

    episode: ExportEpisode
    demonstration: Demonstration
    camera: CameraRecording | None


@dataclass(frozen=True, eq=False)
class ResampledEpisode:
    """An episode on a fixed-rate grid of M samples (see the module's notes).

    Parameters
    ----------
    times : numpy.ndarray, (M,)
        Grid times [s] on the demonstration's clock: times[0] + k / fps.
    timestamps : numpy.ndarray, (M,)
        k / fps [s]: the time from the episode's start.
    positions, quaternions : numpy.ndarray, (M, 3), (M, 4)
        Measured T_base_tool [m], (w, x, y, z).
    joints : numpy.ndarray, (M, 6)
        [rad].
    wrench_raw, wrench_control : numpy.ndarray, (M, 6)
        Sensor frame, and the demonstration's control frame [N, N·m].
    commanded_positions, commanded_quaternions : numpy.ndarray, (M, 3), (M, 4)
        Commanded T_base_tool [m], (w, x, y, z).
    frame_indices : numpy.ndarray of int, (M,), or None
        The camera frame of each grid time, or None without a camera recording.
    """

    loaded: LoadedEpisode
    fps: float
    times: NDArray
    timestamps: NDArray
    positions: NDArray
    quaternions: NDArray
    joints: NDArray
    wrench_raw: NDArray
    wrench_control: NDArray
    commanded_positions: NDArray
    commanded_quaternions: NDArray
    frame_indices: NDArray | None = field(default=None)

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def episode(self) -> ExportEpisode:
        return self.loaded.episode

    @property
    def camera(self) -> CameraRecording | None:
        return self.loaded.camera

    def state(self) -> NDArray:
        """(M, 13) float64: position, quaternion (w, x, y, z), joints (`STATE_NAMES`)."""
        return np.concatenate((self.positions, self.quaternions, self.joints), axis=1)

    def action(self) -> NDArray:
        """(M, 7) float64: the commanded pose, position + quaternion (w, x, y, z)."""
        return np.concatenate((self.commanded_positions, self.commanded_quaternions), axis=1)

    def color(self) -> NDArray | None:
        """(M, H, W, 3) uint8: the camera frame of each grid time, or None."""
        if self.camera is None or self.frame_indices is None:
            return None
        return self.camera.color[self.frame_indices]


class MissingPackageError(HrcaError):
    """An export needs a Python package that is not installed (the ``export`` extra)."""


def require(*modules: str) -> None:
    """Import `modules`, or MissingPackageError saying what to install."""
    for module in modules:
        try:
            importlib.import_module(module)
        except ImportError as error:
            raise MissingPackageError(
                f"this export needs the Python package {module!r}, which is not installed: "
                "pip install 'hrca[export]'"
            ) from error


def check_fps(fps: float) -> float:
    """`fps` as a float, or InvalidInputError unless it is finite and > 0."""
    return positive_float("fps", fps)


def load_episodes(
    episodes: Sequence[ExportEpisode],
    *,
    allow_incomplete: bool = False,
    camera: str = "any",
) -> list[LoadedEpisode]:
    """Check `episodes` and read their files.

    Parameters
    ----------
    episodes : sequence of ExportEpisode
        At least one; indices distinct.
    allow_incomplete : bool
        Accept a demonstration (or camera recording) whose writer never closed it (a crash);
        refused by default.
    camera : {"any", "all-or-none"}
        ``"all-or-none"``: every episode has a camera recording, of one image size, or none
        has (a dataset's video/image feature needs it in every episode).

    Raises
    ------
    InvalidInputError
        No episodes, something that is not an ExportEpisode, a repeated index, a missing
        file, an incomplete file without `allow_incomplete`, a demonstration of fewer than
        2 samples, a camera recording without frames, or cameras that break `camera`.
    FileFormatError
        A file that is not what it should be (from the readers).
    """
    if isinstance(episodes, (str, bytes)) or not isinstance(episodes, Sequence):
        raise InvalidInputError(
            f"episodes must be a sequence of ExportEpisode, got {type(episodes).__name__}"
        )
    if len(episodes) == 0:
        raise InvalidInputError("no episodes to export: give at least one")
    seen: set[int] = set()
    for episode in episodes:
        if not isinstance(episode, ExportEpisode):
            raise InvalidInputError(f"episodes must be ExportEpisode, got {episode!r}")
        if episode.index in seen:
            raise InvalidInputError(f"episode index {episode.index} appears twice")
        seen.add(episode.index)
    loaded = []
    for episode in episodes:
        for what, path in (("demonstration", episode.demonstration), ("camera", episode.camera)):
            if path is not None and not path.is_file():
                partial = path.with_name(path.name + ".partial")
                hint = f" ({partial} is there: a recording that never finished)"
                raise InvalidInputError(
                    f"episode {episode.index}: no {what} file at {path}"
                    + (hint if partial.is_file() else "")
                )
        demonstration = read_demonstration(episode.demonstration)
        if episode.span is not None:
            demonstration = cut(demonstration, *episode.span)
        if not demonstration.complete and not allow_incomplete:
            raise InvalidInputError(
                f"episode {episode.index}: {episode.demonstration} is incomplete (its writer "
                f"never closed it; {len(demonstration)} samples); pass allow_incomplete=True "
                "to export it"
            )
        if len(demonstration) < 2:
            raise InvalidInputError(
                f"episode {episode.index}: {episode.demonstration} holds "
                f"{len(demonstration)} samples, at least 2 are needed"
            )
        recording = None
        if episode.camera is not None:
            recording = read_camera_recording(episode.camera)
            if not recording.complete and not allow_incomplete:
                raise InvalidInputError(
                    f"episode {episode.index}: {episode.camera} is incomplete (its writer never "
                    "closed it); pass allow_incomplete=True to export it"
                )
            if len(recording) == 0:
                raise InvalidInputError(
                    f"episode {episode.index}: the camera recording {episode.camera} has no frames"
                )
        loaded.append(LoadedEpisode(episode, demonstration, recording))
    if camera == "all-or-none":
        with_camera = [item for item in loaded if item.camera is not None]
        if with_camera and len(with_camera) != len(loaded):
            missing = [item.episode.index for item in loaded if item.camera is None]
            raise InvalidInputError(
                "every episode needs a camera recording or none may have one; episodes "
                f"{missing} have none"
            )
        sizes = {item.camera.color.shape[1:3] for item in with_camera if item.camera is not None}
        if len(sizes) > 1:
            raise InvalidInputError(
                f"the camera recordings have different image sizes (H, W): {sorted(sizes)}"
            )
    elif camera != "any":
        raise InvalidInputError(f"camera must be 'any' or 'all-or-none', got {camera!r}")
    return loaded


def grid_size(duration: float, fps: float) -> int:
    """Samples M of the grid covering `duration` [s] at `fps`: ⌈duration·fps⌉ + 1."""
    # A duration that is a whole number of periods within rounding gets no extra sample.
    return math.ceil(duration * fps - 1e-9) + 1


def frame_at(frame_times: NDArray, times: NDArray) -> NDArray:
    """Index (M,) of the latest frame at or before each time (M,) (before the first: 0)."""
    index = np.searchsorted(frame_times, times, side="right") - 1
    return np.clip(index, 0, frame_times.shape[0] - 1)


def resample(loaded: LoadedEpisode, fps: float) -> ResampledEpisode:
    """`loaded` on the grid times[0] + k / fps, k = 0..M−1 (see the module's notes)."""
    fps = check_fps(fps)
    demo = loaded.demonstration
    t = demo.times
    count = grid_size(float(t[-1] - t[0]), fps)
    timestamps = np.arange(count) / fps
    times = t[0] + timestamps

    def linear(values: NDArray) -> NDArray:
        return resample_linear(t, values, times)

    def rotations(values: NDArray) -> NDArray:
        return resample_quaternions(t, quat_continuous(values), times)

    frames = None if loaded.camera is None else frame_at(loaded.camera.times, times)
    return ResampledEpisode(
        loaded=loaded,
        fps=fps,
        times=times,
        timestamps=timestamps,
        positions=linear(demo.positions),
        quaternions=rotations(demo.quaternions),
        joints=linear(demo.joints),
        wrench_raw=linear(demo.wrench_raw),
        wrench_control=linear(demo.wrench_control),
        commanded_positions=linear(demo.commanded_positions),
        commanded_quaternions=rotations(demo.commanded_quaternions),
        frame_indices=frames,
    )


__all__ = [
    "JOINT_NAMES",
    "POSE_NAMES",
    "STATE_NAMES",
    "WRENCH_NAMES",
    "ExportEpisode",
    "LoadedEpisode",
    "MissingPackageError",
    "ResampledEpisode",
    "check_fps",
    "frame_at",
    "grid_size",
    "load_episodes",
    "require",
    "resample",
]
