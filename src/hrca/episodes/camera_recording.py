"""The camera recording of an episode: the RGB-D frames seen while a demonstration was taught,
in a sidecar HDF5 file beside the demonstration (``episode_0000.h5`` → ``episode_0000.camera.h5``).

A `CameraRecordingWriter` appends frames (a time [s] on the demonstration's clock, a colour
image (H, W, 3) uint8 RGB, an aligned depth image (H, W) [m] or none) with the camera's
intrinsics and pose T_base_camera; `read_camera_recording` reads the file back into a
`CameraRecording`. Frames may be few (the real cell takes one before teaching) or come at a
few Hz (the twin's previews during teaching).

Crash safety, as `hrca.recording`'s demonstration file: the recording goes to
``NAME.partial`` beside the target and is renamed onto it when the writer closes; the file is
written in HDF5's SWMR mode, one frame per chunk (gzip-compressed), each frame followed by an
update of the root attribute ``n_frames`` and a flush, so a process that dies leaves a
partial file that reads back with every frame up to the last one added, ``complete`` False.

The layout (format ``"hrca.camera_recording"``, version 1) is documented in
``docs/file-formats.md``.
"""

from __future__ import annotations

import datetime
import math
import os
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Self

import h5py
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.devices import CameraIntrinsics
from hrca.errors import FileFormatError, FileWriteError, HrcaError, InvalidInputError
from hrca.files import make_folder, replace_file, write_error
from hrca.geometry import Pose
from hrca.recording import open_for_reading, partial_target  # one way for both HDF5 files
from hrca.validation import unit_quaternions

FORMAT: Final = "hrca.camera_recording"
VERSION: Final = 1
#: ``episode_0000.h5`` → ``episode_0000.camera.h5``.
CAMERA_SUFFIX: Final = ".camera.h5"
#: gzip level of the frame chunks (1–9: 4 keeps a 640×480 frame's write to a few ms).
GZIP_LEVEL: Final = 4
_LIBVER: Final = ("v110", "v110")  # SWMR needs ≥ 1.10; capped so HDF5 1.10+ can read it
# ``has_depth``: unknown until the first frame says.
_DEPTH_UNKNOWN, _DEPTH_NO, _DEPTH_YES = -1, 0, 1


def camera_path(demo_path: str | os.PathLike) -> Path:
    """The camera recording beside a demonstration: ``episode_0000.h5`` → ``episode_0000.camera.h5``
    (a name without ``.h5`` gets the suffix appended)."""
    demo_path = Path(demo_path)
    stem = demo_path.name[:-3] if demo_path.name.endswith(".h5") else demo_path.name
    return demo_path.with_name(stem + CAMERA_SUFFIX)


class CameraRecordingClosedError(HrcaError):
    """A frame was added to a `CameraRecordingWriter` that has been closed."""


@dataclass(frozen=True, eq=False)
class CameraRecording:
    """The frames of one camera recording, as read back by `read_camera_recording`.

    Parameters
    ----------
    times : numpy.ndarray, (K,)
        Frame times [s], on the demonstration's clock, strictly increasing.
    color : numpy.ndarray, (K, H, W, 3) uint8
        RGB images.
    depth : numpy.ndarray, (K, H, W) float32, or None
        Depth [m] aligned to colour (0 where nothing was measured); None if the recording has
        no depth.
    intrinsics : CameraIntrinsics
        Of the colour image (and the aligned depth).
    T_base_camera : Pose
        The camera's optical frame (x right, y down, z forward) in the robot's base frame.
    complete : bool
        False if the writer never closed the file (a crash): the frames end at the last one
        added.
    metadata : dict
        The root attributes (format, version, created, closed, notes, …).
    """

    times: NDArray
    color: NDArray
    depth: NDArray | None
    intrinsics: CameraIntrinsics
    T_base_camera: Pose
    complete: bool
    metadata: dict[str, Any]

    def __len__(self) -> int:
        return int(self.times.shape[0])


def _now_iso() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds")


class CameraRecordingWriter:
    """Records the camera frames of one episode into a new HDF5 file, crash-safely.

    The recording goes to `partial_path` (the target's name + ``.partial``), which `close`
    renames onto `path`; after a crash (or `abandon`, or an exception in the ``with`` block)
    it stays, readable, under its partial name.

    Parameters
    ----------
    path : str or os.PathLike
        The file to create (see `camera_path`); an existing file, or a partial file left by a
        recording that never finished, is refused unless `overwrite`.
    intrinsics : CameraIntrinsics
        Of the colour image; every frame must be ``intrinsics.height × intrinsics.width``.
    T_base_camera : Pose
        The camera's optical frame in the robot's base frame.
    overwrite : bool
        Replace an existing file (when the recording is closed).
    notes : str
        Free-form notes.

    Raises
    ------
    InvalidInputError
        On a bad argument, or an existing target or partial file without `overwrite`.
    FileWriteError
        If the partial file cannot be created.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        intrinsics: CameraIntrinsics,
        T_base_camera: Pose,
        overwrite: bool = False,
        *,
        notes: str = "",
    ) -> None:
        if not isinstance(intrinsics, CameraIntrinsics):
            raise InvalidInputError(f"intrinsics must be a CameraIntrinsics, got {intrinsics!r}")
        if not isinstance(T_base_camera, Pose):
            raise InvalidInputError(f"T_base_camera must be a Pose, got {T_base_camera!r}")
        if not isinstance(notes, str):
            raise InvalidInputError(f"notes must be a string, got {notes!r}")
        self.path = Path(path)
        self.intrinsics = intrinsics
        #: Where the recording is until `close` renames it onto `path`.
        self.partial_path = partial_target(self.path, overwrite)
        self._n_frames = 0
        self._has_depth = _DEPTH_UNKNOWN
        self._last_time = -math.inf
        self._closed = False
        self._failure: FileWriteError | None = None

        make_folder(self.path)
        try:
            self._file = h5py.File(self.partial_path, "w", libver=_LIBVER)
        except OSError as error:
            raise write_error(self.path, error) from error
        try:
            self._create_layout(intrinsics, T_base_camera, notes)
            self._file.swmr_mode = True
            self._file.flush()
        except BaseException:
            self._file.close()
            self.partial_path.unlink(missing_ok=True)
            raise

    def _create_layout(self, intrinsics: CameraIntrinsics, T_base_camera: Pose, notes: str) -> None:
        f = self._file
        f.attrs["format"] = FORMAT
        f.attrs["version"] = np.int64(VERSION)
        f.attrs["units"] = "SI: s, m; colour uint8 RGB"
        f.attrs["quaternion_order"] = "wxyz"
        f.attrs["created"] = _now_iso()
        # Fixed-size strings and numbers, updated in place (SWMR allows no new attributes).
        f.attrs.create("closed", "".ljust(32), dtype=h5py.string_dtype("utf-8", 32))
        f.attrs["notes"] = notes
        f.attrs["n_frames"] = np.int64(0)
        f.attrs["has_depth"] = np.int8(_DEPTH_UNKNOWN)
        f.attrs["complete"] = np.int8(0)

        group = f.create_group("intrinsics")
        group.attrs["width"] = np.int64(intrinsics.width)
        group.attrs["height"] = np.int64(intrinsics.height)
        for name in ("fx", "fy", "cx", "cy"):
            group.attrs[name] = float(getattr(intrinsics, name))
        group.create_dataset("distortion", data=np.asarray(intrinsics.distortion, dtype=float))
        group.attrs["units"] = "px"

        camera = f.create_group("T_base_camera")
        camera.create_dataset("position", data=T_base_camera.position)
        camera.create_dataset("quaternion", data=T_base_camera.quaternion)
        camera["position"].attrs["units"] = "m"

        h, w = intrinsics.height, intrinsics.width
        frames = f.create_group("frames")
        frames.create_dataset("time", shape=(0,), maxshape=(None,), chunks=(64,), dtype=np.float64)
        frames["time"].attrs["units"] = "s"
        frames.create_dataset(
            "color",
            shape=(0, h, w, 3),
            maxshape=(None, h, w, 3),
            chunks=(1, h, w, 3),
            dtype=np.uint8,
            compression="gzip",
            compression_opts=GZIP_LEVEL,
        )
        frames["color"].attrs["description"] = "RGB, uint8"
        frames.create_dataset(
            "depth",
            shape=(0, h, w),
            maxshape=(None, h, w),
            chunks=(1, h, w),
            dtype=np.float32,
            compression="gzip",
            compression_opts=GZIP_LEVEL,
        )
        frames["depth"].attrs["units"] = "m"
        frames["depth"].attrs["description"] = "depth aligned to colour, 0 = no measurement"

    @property
    def n_frames(self) -> int:
        """Frames recorded (each on disk once `add` returns)."""
        return self._n_frames

    @property
    def closed(self) -> bool:
        return self._closed

    def add(self, time_s: float, color: ArrayLike, depth: ArrayLike | None = None) -> None:
        """Record one frame, written and flushed at once.

        Parameters
        ----------
        time_s : float
            The frame's time [s] on the demonstration's clock, greater than the previous one's.
        color : array_like, (H, W, 3) uint8
            RGB image of the intrinsics' size.
        depth : array_like, (H, W), or None
            Depth [m], finite and ≥ 0 (0: nothing measured). Either every frame of a recording
            has depth or none has.

        Raises
        ------
        InvalidInputError
            On a bad shape, dtype or value, a time that does not increase, or depth given to
            some frames and not others; the frame is then not recorded.
        CameraRecordingClosedError
            After `close` or `abandon`.
        FileWriteError
            If the file cannot be written; the frames before stay readable.
        """
        if self._closed:
            raise CameraRecordingClosedError(
                f"cannot add a frame: the camera recording {self.path} is closed"
            )
        if self._failure is not None:
            raise self._failure
        if isinstance(time_s, bool) or not isinstance(
            time_s, (int, float, np.integer, np.floating)
        ):
            raise InvalidInputError(f"time_s must be a number [s], got {time_s!r}")
        time_s = float(time_s)
        if not math.isfinite(time_s):
            raise InvalidInputError(f"time_s must be finite, got {time_s}")
        if not time_s > self._last_time:
            raise InvalidInputError(
                f"frame times must increase: {time_s} s follows {self._last_time} s"
            )
        h, w = self.intrinsics.height, self.intrinsics.width
        color = np.asarray(color)
        if color.shape != (h, w, 3) or color.dtype != np.uint8:
            raise InvalidInputError(
                f"color must be a ({h}, {w}, 3) uint8 RGB image (the intrinsics' size), got "
                f"shape {color.shape}, dtype {color.dtype}"
            )
        depth_array = None
        if depth is not None:
            depth_array = np.asarray(depth, dtype=np.float32)
            if depth_array.shape != (h, w):
                raise InvalidInputError(
                    f"depth must be a ({h}, {w}) image [m], got shape {depth_array.shape}"
                )
            if not np.isfinite(depth_array).all() or (depth_array < 0).any():
                raise InvalidInputError("depth must be finite and ≥ 0 [m] (0: no measurement)")
        has_depth = _DEPTH_NO if depth_array is None else _DEPTH_YES
        if self._has_depth != _DEPTH_UNKNOWN and has_depth != self._has_depth:
            raise InvalidInputError(
                "either every frame of a camera recording has depth or none has: this frame "
                + ("has depth, the first had none" if depth_array is not None else "has none")
            )
        try:
            self._write(time_s, color, depth_array, has_depth)
        except (OSError, RuntimeError) as error:
            self._failure = FileWriteError(
                f"{self.partial_path} could not be written ({error}); its first "
                f"{self._n_frames} frames are on disk"
            )
            raise self._failure from error
        self._last_time = time_s

    def _write(self, time_s: float, color: NDArray, depth: NDArray | None, has_depth: int) -> None:
        frames = self._file["frames"]
        end = self._n_frames + 1
        frames["time"].resize(end, axis=0)
        frames["time"][end - 1] = time_s
        frames["color"].resize(end, axis=0)
        frames["color"][end - 1] = color
        if depth is not None:
            frames["depth"].resize(end, axis=0)
            frames["depth"][end - 1] = depth
        self._file.flush()
        # The count is updated after the frame it vouches for is on disk.
        if self._has_depth == _DEPTH_UNKNOWN:
            self._file.attrs.modify("has_depth", np.int8(has_depth))
            self._has_depth = has_depth
        self._file.attrs.modify("n_frames", np.int64(end))
        self._file.flush()
        self._n_frames = end

    def close(self) -> None:
        """Mark the file complete, close it and rename it onto `path` (idempotent).

        Raises
        ------
        InvalidInputError, FileWriteError
            If `path` is no longer a regular file, or the rename fails: the recording is then
            left, complete, at `partial_path`.
        """
        if self._finish(complete=True):
            replace_file(self.partial_path, self.path)

    def abandon(self) -> None:
        """Close the file as it is, unfinished (``complete`` 0), at `partial_path` (idempotent;
        a no-op after `close`)."""
        self._finish(complete=False)

    def _finish(self, complete: bool) -> bool:
        if self._closed:
            return False
        try:
            if complete and self._failure is None:
                self._file.attrs.modify("closed", _now_iso().ljust(32))
                self._file.attrs.modify("complete", np.int8(1))
                self._file.flush()
            elif complete:
                raise self._failure
        finally:
            self._closed = True
            try:
                self._file.close()
            except (OSError, RuntimeError):
                if self._failure is None:
                    raise
        return True

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if error is None:
            self.close()
        else:
            self.abandon()


# -- reading ------------------------------------------------------------------------------


def _attr(group: h5py.Group | h5py.File, name: str, where: str) -> Any:
    if name not in group.attrs:
        raise FileFormatError(f"{where}: missing attribute {group.name.rstrip('/')}@{name}")
    value = group.attrs[name]
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _member(group: h5py.Group, name: str, kind: type, where: str) -> Any:
    if name not in group or not isinstance(group[name], kind):
        what = "group" if kind is h5py.Group else "dataset"
        raise FileFormatError(f"{where}: missing {what} {group.name.rstrip('/')}/{name}")
    return group[name]


def read_camera_recording(path: str | os.PathLike) -> CameraRecording:
    """Read a camera recording written by `CameraRecordingWriter`.

    A file whose writer never closed it (a crash) reads back up to the last frame added, with
    ``complete`` False.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    FileFormatError
        If the file is not HDF5 (or is damaged), is of another format or an unsupported
        version, lacks a group, dataset or attribute of the layout, has frames of another
        size than its intrinsics, times that do not increase, or a camera pose that is not
        one.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no camera recording at {path}")
    with open_for_reading(path) as f:
        try:
            return _read(f, str(path))
        except FileFormatError:
            raise
        except (OSError, KeyError, TypeError, ValueError) as error:
            raise FileFormatError(f"{path} is damaged: {error}") from error


def _read(f: h5py.File, where: str) -> CameraRecording:
    found = f.attrs.get("format")
    found = found.decode("utf-8") if isinstance(found, bytes) else found
    if found != FORMAT:
        raise FileFormatError(f"{where} has format {found!r}, expected {FORMAT!r}")
    version = f.attrs.get("version")
    version = version.item() if isinstance(version, np.generic) else version
    if not isinstance(version, int) or version != VERSION:
        raise FileFormatError(
            f"{where} has version {version!r} of {FORMAT}; this hrca reads [{VERSION}]"
        )
    complete = bool(_attr(f, "complete", where))
    n_frames = int(_attr(f, "n_frames", where))
    has_depth = int(_attr(f, "has_depth", where))

    group = _member(f, "intrinsics", h5py.Group, where)
    distortion = np.asarray(_member(group, "distortion", h5py.Dataset, where)[()], dtype=float)
    if distortion.shape != (5,):
        raise FileFormatError(f"{where}: /intrinsics/distortion has shape {distortion.shape}")
    intrinsics = CameraIntrinsics(
        width=int(_attr(group, "width", where)),
        height=int(_attr(group, "height", where)),
        fx=float(_attr(group, "fx", where)),
        fy=float(_attr(group, "fy", where)),
        cx=float(_attr(group, "cx", where)),
        cy=float(_attr(group, "cy", where)),
        distortion=tuple(float(d) for d in distortion),
    )
    camera = _member(f, "T_base_camera", h5py.Group, where)
    try:
        quaternion = unit_quaternions(
            f"{where}: /T_base_camera/quaternion",
            _member(camera, "quaternion", h5py.Dataset, where)[()],
        )
        T_base_camera = Pose(_member(camera, "position", h5py.Dataset, where)[()], quaternion)
    except InvalidInputError as error:
        raise FileFormatError(f"{where}: T_base_camera is not a valid pose: {error}") from error

    frames = _member(f, "frames", h5py.Group, where)
    h, w = intrinsics.height, intrinsics.width
    times_d = _member(frames, "time", h5py.Dataset, where)
    color_d = _member(frames, "color", h5py.Dataset, where)
    depth_d = _member(frames, "depth", h5py.Dataset, where)
    for dataset, shape in ((times_d, ()), (color_d, (h, w, 3)), (depth_d, (h, w))):
        if dataset.ndim != 1 + len(shape) or dataset.shape[1:] != shape:
            expected = "(K,)" if not shape else f"(K, {', '.join(map(str, shape))})"
            raise FileFormatError(
                f"{where}: {dataset.name} has shape {dataset.shape}, expected {expected} "
                f"(the intrinsics' image is {w}×{h})"
            )
    if color_d.dtype != np.uint8:
        raise FileFormatError(f"{where}: /frames/color has dtype {color_d.dtype}, expected uint8")
    lengths = [times_d.shape[0], color_d.shape[0]]
    if has_depth == _DEPTH_YES:
        lengths.append(depth_d.shape[0])
    if complete and any(length != n_frames for length in lengths):
        raise FileFormatError(f"{where}: n_frames = {n_frames} but the frames hold {lengths}")
    # After a crash a frame may have been half written: trust only what n_frames vouches for.
    n = min(n_frames, *lengths)
    times = np.asarray(times_d[:n], dtype=np.float64)
    if not np.isfinite(times).all() or (np.diff(times) <= 0).any():
        raise FileFormatError(f"{where}: /frames/time must be finite and strictly increasing")
    color = np.asarray(color_d[:n])
    depth = np.asarray(depth_d[:n], dtype=np.float32) if has_depth == _DEPTH_YES else None
    metadata = {name: _attr(f, name, where) for name in f.attrs}
    metadata["closed"] = str(metadata.get("closed", "")).strip()
    return CameraRecording(
        times=times,
        color=color,
        depth=depth,
        intrinsics=intrinsics,
        T_base_camera=T_base_camera,
        complete=complete,
        metadata=metadata,
    )


__all__ = [
    "CAMERA_SUFFIX",
    "FORMAT",
    "VERSION",
    "CameraRecording",
    "CameraRecordingClosedError",
    "CameraRecordingWriter",
    "camera_path",
    "read_camera_recording",
]
