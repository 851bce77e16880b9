"""The demonstration file: one versioned HDF5 file per kinesthetic demonstration.

A `DemonstrationWriter` records, once per control cycle, the time, the measured and the
commanded tool pose, the joint positions and the raw and compensated wrench, plus the pedal
and task-step events, the controller, its gains, the sensor mounting and the demonstrated
hole's pose. `read_demonstration` reads such a file back into a `Demonstration`.

The layout (format ``"hrca.demonstration"``, version 1) is documented in
``docs/file-formats.md``; any HDF5 reader (h5py, MATLAB, HDFView) can read it without hrca.

Crash safety: the recording goes to a file beside the target, ``NAME.partial`` (for
``demo.h5``: ``demo.h5.partial``), which replaces the target only when the writer closes it;
until then an existing file at the target stays as it was. Samples are buffered in memory
and written in blocks (every `flush_every` samples, 50 by default, i.e. 175 ms at 3.5 ms per
cycle); each block is followed by an HDF5 flush. The file is written in HDF5's
single-writer/multiple-reader (SWMR) mode, in which the library orders its metadata writes
so that the file on disk is readable at every moment. The root attribute ``n_samples`` (and
``n_events``) says how many rows are valid; it is updated after each block has been
written. A process that dies mid-recording therefore leaves the partial file, which reads
back with every sample up to the last flush, and with ``complete`` False. Units are SI,
quaternions (w, x, y, z); the reader refuses quaternions whose norm is off 1 by more than
`hrca.validation.QUATERNION_NORM_TOLERANCE`.
"""

from __future__ import annotations

import ctypes
import datetime
import logging
import math
import os
import resource
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Self

import h5py
import numpy as np
from h5py import h5f, h5p
from numpy.typing import ArrayLike, NDArray

from hrca.errors import FileFormatError, FileWriteError, HrcaError, InvalidInputError
from hrca.files import make_folder, replace_file, writable_target, write_error
from hrca.geometry import Pose
from hrca.validation import finite_array, unit_quaternions

log = logging.getLogger(__name__)

FORMAT: Final = "hrca.demonstration"
VERSION: Final = 1
CONTROLLERS: Final = ("ktc", "native", "scripted")
CONTROL_FRAMES: Final = ("tool", "base")
#: Largest event name, in bytes of UTF-8 (names are stored as fixed-length strings).
MAX_EVENT_NAME_BYTES: Final = 32
#: Appended to the target's name for the file a recording goes to until it is closed.
PARTIAL_SUFFIX: Final = ".partial"
#: A block is written only with room for this many blocks left: a write that runs into a
#: full disk can leave an HDF5 file unreadable, flushed samples and all.
ROOM_BLOCKS: Final = 3

# Per-sample datasets under /samples: name -> (width or None for (N,), units, frame, meaning).
_SAMPLE_FIELDS: Final[dict[str, tuple[int | None, str, str, str]]] = {
    "time": (None, "s", "", "time of the control cycle"),
    "T_base_tool_position": (3, "m", "base", "measured tool centre point"),
    "T_base_tool_quaternion": (4, "1", "base", "measured tool orientation (w, x, y, z)"),
    "joint_positions": (6, "rad", "", "measured joint positions q1..q6"),
    "wrench_sensor": (6, "N, N·m", "sensor", "raw wrench [fx, fy, fz, tx, ty, tz]"),
    "wrench_control": (
        6,
        "N, N·m",
        "control",
        "compensated wrench (tared, gravity-compensated, filtered) [fx, fy, fz, tx, ty, tz]",
    ),
    "T_base_command_position": (3, "m", "base", "commanded tool centre point"),
    "T_base_command_quaternion": (4, "1", "base", "commanded tool orientation (w, x, y, z)"),
}
# Column ranges of each field in the writer's (block, 33) buffer.
_COLUMNS: Final[dict[str, slice]] = {}
_start = 0
for _name, (_width, *_rest) in _SAMPLE_FIELDS.items():
    _COLUMNS[_name] = slice(_start, _start + (_width or 1))
    _start += _width or 1
_ROW_WIDTH: Final = _start
del _start, _name, _width, _rest

_EVENT_NAME_DTYPE: Final = h5py.string_dtype("utf-8", MAX_EVENT_NAME_BYTES)
#: Metadata read attempts of the SWMR reader of a file whose writer died (`_swmr_file_access`).
_SWMR_READ_ATTEMPTS: Final = 2
_LIBVER: Final = ("v110", "v110")  # SWMR needs ≥ 1.10; capped so HDF5 1.10+ can read it


def _append_rows(dataset: h5py.Dataset, start: int, values: NDArray) -> None:
    """Grow `dataset` along axis 0 and write `values` at row `start`.

    h5py's low-level API: a third of the cost of ``dataset[start:] = values``.
    """
    dataset_id = dataset.id
    dataset_id.set_extent((start + values.shape[0], *values.shape[1:]))
    file_space = dataset_id.get_space()
    file_space.select_hyperslab((start,) + (0,) * (values.ndim - 1), values.shape)
    dataset_id.write(h5py.h5s.create_simple(values.shape), file_space, values)


class RecordingClosedError(HrcaError):
    """Data was appended to a `DemonstrationWriter` that has been closed."""


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One recorded demonstration, as read back by `read_demonstration`.

    Parameters
    ----------
    times : numpy.ndarray, (N,)
        Sample times [s].
    positions, quaternions : numpy.ndarray, (N, 3) and (N, 4)
        Measured tool pose T_base_tool [m], (w, x, y, z).
    joints : numpy.ndarray, (N, 6)
        Joint positions [rad].
    wrench_raw : numpy.ndarray, (N, 6)
        [fx, fy, fz, tx, ty, tz] in the sensor frame [N, N·m].
    wrench_control : numpy.ndarray, (N, 6)
        Compensated wrench in the control frame (``metadata["control_frame"]``) [N, N·m].
    commanded_positions, commanded_quaternions : numpy.ndarray, (N, 3) and (N, 4)
        Commanded tool pose, base frame [m], (w, x, y, z).
    events : list of (float, str)
        (time [s], name) of each event.
    hole : Pose or None
        T_base_hole, the demonstrated hole in the base frame, if it was set.
    T_tool_sensor : Pose
        The sensor frame in the tool frame.
    gains : dict of str to float or array
        The controller's gains, as given to the writer.
    metadata : dict
        The root attributes: robot, controller, sensor_frame, control_frame, created, closed,
        notes, units, quaternion_order, format, version.
    complete : bool
        False if the writer never closed the file (a crash): the data ends at its last flush.
    """

    times: NDArray
    positions: NDArray
    quaternions: NDArray
    joints: NDArray
    wrench_raw: NDArray
    wrench_control: NDArray
    commanded_positions: NDArray
    commanded_quaternions: NDArray
    events: list[tuple[float, str]]
    hole: Pose | None
    T_tool_sensor: Pose
    gains: dict[str, float | NDArray]
    metadata: dict[str, Any]
    complete: bool

    def __len__(self) -> int:
        return int(self.times.shape[0])

    def tool_pose(self, index: int) -> Pose:
        """The measured tool pose T_base_tool of sample `index`."""
        return Pose(self.positions[index], self.quaternions[index])


def _now_iso() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds")


def _check_gains(gains: Mapping[str, ArrayLike]) -> dict[str, float | NDArray]:
    if not isinstance(gains, Mapping):
        raise InvalidInputError(
            f"gains must be a mapping of name to number or array, got {gains!r}"
        )
    checked: dict[str, float | NDArray] = {}
    for name, value in gains.items():
        if not isinstance(name, str) or not name or "/" in name:
            raise InvalidInputError(
                f"gain names must be non-empty strings without '/', got {name!r}"
            )
        array = finite_array(f"gains[{name!r}]", value)
        checked[name] = float(array) if array.ndim == 0 else array
    return checked


def _six(name: str, value: ArrayLike) -> NDArray:
    """`value` as a (6,) float array, or InvalidInputError."""
    if type(value) is not np.ndarray:
        try:
            value = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise InvalidInputError(f"{name} must be numeric, got {value!r}") from error
    if value.shape != (6,):
        raise InvalidInputError(f"{name} must have shape (6,), got {value.shape}")
    if value.dtype.kind not in "fiu":
        raise InvalidInputError(f"{name} must be numeric, got dtype {value.dtype}")
    return value


def _choice(name: str, value: str, options: tuple[str, ...]) -> str:
    if value not in options:
        raise InvalidInputError(f"{name} must be one of {list(options)}, got {value!r}")
    return value


class DemonstrationWriter:
    """Records one demonstration into a new HDF5 file, crash-safely.

    The recording goes to `partial_path` (the target's name + ``.partial``, in the target's
    folder), which `close` renames onto `path`: an existing file at `path` stays intact until
    then, and after a crash (or `abandon`) the recording is left, readable, under its partial
    name.

    Parameters
    ----------
    path : str or os.PathLike
        The file to create; an existing file is refused unless `overwrite`, as is a partial
        file left by a recording that never finished (with `overwrite` it is replaced, and a
        warning logged). Anything there but a regular file is refused (a symbolic link is
        followed).
    robot : str
        The robot's name, e.g. ``"MELFA RV-5AS-D (sim)"``.
    controller : {"ktc", "native", "scripted"}
        Which teaching controller moved the robot.
    gains : mapping of str to number or array
        The controller's gains (e.g. stiffness (6,) [N/m, N·m/rad], accommodation (6,)).
    T_tool_sensor : Pose
        The F/T sensor frame in the tool frame.
    sensor_frame : str
        Name of the sensor frame.
    control_frame : {"tool", "base"}
        The frame of the compensated wrench.
    T_base_hole : Pose, optional
        The demonstrated hole; may be given later with `set_hole`.
    notes : str
        Free-form notes.
    flush_every : int
        Samples per block: the buffer is written and the file flushed every that many samples
        (and on `flush` and `close`). A crash loses at most the samples since the last block.
    overwrite : bool
        Replace an existing file (when the recording is closed).

    Raises
    ------
    InvalidInputError
        On a bad argument, an existing target or partial file without `overwrite`, or a
        target that is not a regular file.
    FileWriteError
        If the partial file cannot be created.

    Notes
    -----
    Use it as a context manager (a block that raises leaves the recording unfinished: as
    `abandon`), or call `close` yourself; `append` runs once per control cycle and costs a
    few µs (a block write costs about a millisecond every `flush_every`).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        robot: str,
        controller: str,
        gains: Mapping[str, ArrayLike],
        T_tool_sensor: Pose,
        sensor_frame: str,
        control_frame: str = "tool",
        T_base_hole: Pose | None = None,
        notes: str = "",
        flush_every: int = 50,
        overwrite: bool = False,
    ) -> None:
        for name, value in (("robot", robot), ("sensor_frame", sensor_frame), ("notes", notes)):
            if not isinstance(value, str):
                raise InvalidInputError(f"{name} must be a string, got {value!r}")
        _choice("controller", controller, CONTROLLERS)
        _choice("control_frame", control_frame, CONTROL_FRAMES)
        if not isinstance(T_tool_sensor, Pose):
            raise InvalidInputError(f"T_tool_sensor must be a Pose, got {T_tool_sensor!r}")
        if isinstance(flush_every, bool) or not isinstance(flush_every, int) or flush_every < 1:
            raise InvalidInputError(f"flush_every must be an integer ≥ 1, got {flush_every!r}")
        checked_gains = _check_gains(gains)

        self.path = Path(path)
        target = writable_target(self.path)
        #: Where the recording is until `close` renames it onto `path`.
        self.partial_path = target.with_name(target.name + PARTIAL_SUFFIX)
        writable_target(self.partial_path)
        if target.exists() and not overwrite:
            raise InvalidInputError(f"{self.path} exists; pass overwrite=True to replace it")
        if self.partial_path.exists():
            if not overwrite:
                raise InvalidInputError(
                    f"{self.partial_path} exists, left by a recording that did not finish "
                    "(read it, move it away, or pass overwrite=True to replace it)"
                )
            log.warning("replacing %s, left by a recording that did not finish", self.partial_path)
        self._block = flush_every
        self._buffer = np.empty((flush_every, _ROW_WIDTH))
        # Views made once: each append fills one row with a single concatenate.
        self._rows = list(self._buffer)
        self._tails = [row[1:] for row in self._rows]
        self._buffered = 0
        self._written = 0
        self._durable = 0
        self._failure: FileWriteError | None = None
        self._last_time = -math.inf
        self._events: list[tuple[float, str]] = []
        self._n_events = 0
        self._closed = False

        make_folder(self.path)
        try:
            self._file = h5py.File(self.partial_path, "w", libver=_LIBVER)
        except OSError as error:
            raise write_error(self.path, error) from error
        try:
            self._create_layout(
                robot, controller, checked_gains, T_tool_sensor, sensor_frame, control_frame, notes
            )
            if T_base_hole is not None:
                self._write_hole(T_base_hole)
            self._file.swmr_mode = True
            self._file.flush()
        except BaseException:
            self._file.close()
            self.partial_path.unlink(missing_ok=True)
            raise

    # -- layout ---------------------------------------------------------------------------

    def _create_layout(
        self,
        robot: str,
        controller: str,
        gains: dict[str, float | NDArray],
        T_tool_sensor: Pose,
        sensor_frame: str,
        control_frame: str,
        notes: str,
    ) -> None:
        f = self._file
        f.attrs["format"] = FORMAT
        f.attrs["version"] = np.int64(VERSION)
        f.attrs["robot"] = robot
        f.attrs["controller"] = controller
        f.attrs["sensor_frame"] = sensor_frame
        f.attrs["control_frame"] = control_frame
        f.attrs["units"] = "SI: s, m, rad, N, N·m"
        f.attrs["quaternion_order"] = "wxyz"
        f.attrs["created"] = _now_iso()
        # Fixed-size strings so that close can update it in place (SWMR allows no new attributes).
        f.attrs.create("closed", "".ljust(32), dtype=h5py.string_dtype("utf-8", 32))
        f.attrs["notes"] = notes
        f.attrs["n_samples"] = np.int64(0)
        f.attrs["n_events"] = np.int64(0)
        f.attrs["complete"] = np.int8(0)

        samples = f.create_group("samples")
        chunk = max(self._block, 64)
        for name, (width, units, frame, meaning) in _SAMPLE_FIELDS.items():
            shape = (0,) if width is None else (0, width)
            dataset = samples.create_dataset(
                name,
                shape=shape,
                maxshape=(None, *shape[1:]),
                chunks=(chunk, *shape[1:]),
                dtype=np.float64,
            )
            dataset.attrs["units"] = units
            dataset.attrs["description"] = meaning
            if frame:
                dataset.attrs["frame"] = frame

        events = f.create_group("events")
        events.create_dataset("time", shape=(0,), maxshape=(None,), chunks=(64,), dtype=np.float64)
        events["time"].attrs["units"] = "s"
        events.create_dataset(
            "name", shape=(0,), maxshape=(None,), chunks=(64,), dtype=_EVENT_NAME_DTYPE
        )

        sensor = f.create_group("T_tool_sensor")
        sensor.create_dataset("position", data=T_tool_sensor.position)
        sensor.create_dataset("quaternion", data=T_tool_sensor.quaternion)
        sensor["position"].attrs["units"] = "m"

        hole = f.create_group("T_base_hole")
        hole.create_dataset("position", shape=(0, 3), maxshape=(1, 3), dtype=np.float64)
        hole.create_dataset("quaternion", shape=(0, 4), maxshape=(1, 4), dtype=np.float64)
        hole["position"].attrs["units"] = "m"

        group = f.create_group("controller_gains")
        for name, value in gains.items():
            group.attrs[name] = value

    def _write_hole(self, T_base_hole: Pose) -> None:
        hole = self._file["T_base_hole"]
        for name, value in (
            ("position", T_base_hole.position),
            ("quaternion", T_base_hole.quaternion),
        ):
            hole[name].resize(1, axis=0)
            hole[name][0] = value

    # -- recording ------------------------------------------------------------------------

    def _check_open(self, action: str) -> None:
        if self._closed:
            raise RecordingClosedError(f"cannot {action}: the recording {self.path} is closed")

    def set_hole(self, T_base_hole: Pose) -> None:
        """Set (or replace) the demonstrated hole's pose T_base_hole (base frame).

        Written and flushed at once.

        Raises
        ------
        InvalidInputError
            If `T_base_hole` is not a Pose.
        RecordingClosedError
            After `close`.
        """
        self._check_open("set the hole")
        if not isinstance(T_base_hole, Pose):
            raise InvalidInputError(f"T_base_hole must be a Pose, got {T_base_hole!r}")
        self._write_hole(T_base_hole)
        self._file.flush()

    def append(
        self,
        time: float,
        tool: Pose,
        joints: ArrayLike,
        wrench_raw: ArrayLike,
        wrench_control: ArrayLike,
        commanded: Pose,
    ) -> None:
        """Record one control cycle.

        Parameters
        ----------
        time : float
            The sample's time [s], strictly greater than the previous sample's.
        tool : Pose
            Measured T_base_tool.
        joints : array_like, (6,)
            Joint positions [rad].
        wrench_raw : array_like, (6,)
            [fx, fy, fz, tx, ty, tz] in the sensor frame [N, N·m].
        wrench_control : array_like, (6,)
            The compensated wrench in the control frame [N, N·m].
        commanded : Pose
            Commanded T_base_tool.

        Raises
        ------
        InvalidInputError
            On a wrong shape or type, NaN or Inf, or a time that does not increase; the
            sample is then not recorded.
        RecordingClosedError
            After `close`.
        FileWriteError
            If the file cannot be written (see `_write_block`); the samples since the last
            block are then not on disk (`durable` says how many are).
        """
        if self._closed:
            self._check_open("append")
        if self._failure is not None:
            raise self._failure
        row = self._rows[self._buffered]
        try:
            row[0] = time
        except (TypeError, ValueError) as error:
            raise InvalidInputError(f"time must be a number [s], got {time!r}") from error
        if type(tool) is not Pose or type(commanded) is not Pose:
            for name, pose in (("tool", tool), ("commanded", commanded)):
                if not isinstance(pose, Pose):
                    raise InvalidInputError(f"{name} must be a Pose, got {pose!r}")
        np.concatenate(
            (
                tool.position,
                tool.quaternion,
                _six("joints", joints),
                _six("wrench_raw", wrench_raw),
                _six("wrench_control", wrench_control),
                commanded.position,
                commanded.quaternion,
            ),
            out=self._tails[self._buffered],
        )
        # One sum finds any NaN or Inf (an overflow of huge values is sorted out below).
        if not math.isfinite(row.sum()):
            self._refuse_non_finite(row)
        if not row[0] > self._last_time:
            raise InvalidInputError(f"time must increase: {row[0]} s follows {self._last_time} s")
        self._last_time = row[0]
        self._buffered += 1
        if self._buffered == self._block:
            self._write_block()

    @staticmethod
    def _refuse_non_finite(row: NDArray) -> None:
        """Raise naming the first field with NaN or Inf (return if there is none)."""
        names = {"time": "time", "joint_positions": "joints", "wrench_sensor": "wrench_raw"}
        for field_name, columns in _COLUMNS.items():
            values = row[columns]
            if not np.isfinite(values).all():
                name = names.get(field_name, field_name)
                index = int(np.argmax(~np.isfinite(values)))
                raise InvalidInputError(
                    f"{name} holds NaN or Inf (first at index {index}); sample not recorded"
                )

    def event(self, time: float, name: str) -> None:
        """Record an event `name` at `time` [s]; written with the next block.

        Events are pedal presses and task steps: ``"pedal"``, ``"start"``, ``"insert"``,
        ``"stop"``, ….

        Raises
        ------
        InvalidInputError
            If the time is not finite or the name is empty or longer than 32 bytes of UTF-8.
        """
        self._check_open("record an event")
        if isinstance(time, bool) or not isinstance(time, (int, float, np.floating, np.integer)):
            raise InvalidInputError(f"event time must be a number [s], got {time!r}")
        if not math.isfinite(time):
            raise InvalidInputError(f"event time must be finite, got {time!r}")
        if not isinstance(name, str) or not name:
            raise InvalidInputError(f"event name must be a non-empty string, got {name!r}")
        if len(name.encode("utf-8")) > MAX_EVENT_NAME_BYTES:
            raise InvalidInputError(
                f"event name must be at most {MAX_EVENT_NAME_BYTES} bytes of UTF-8, got {name!r}"
            )
        self._events.append((float(time), name))

    def flush(self) -> None:
        """Write what is buffered (samples and events) and flush the file."""
        self._check_open("flush")
        self._write_block()

    def _write_block(self) -> None:
        """Write the buffer and flush the file.

        Raises
        ------
        FileWriteError
            If the file cannot be written (a full disk, a file size limit): the samples of
            this block are not on disk, nothing more is written, and every later `append`
            says so; the `durable` samples stay readable.
        """
        if self._failure is not None:
            raise self._failure
        room = _room(self.partial_path)
        if room < ROOM_BLOCKS * self._buffer.nbytes:  # (the buffer holds one block)
            self._failure = FileWriteError(
                f"{self.partial_path}: the disk is (almost) full ({room} bytes left, less "
                f"than {ROOM_BLOCKS} blocks); nothing more is written, its first "
                f"{self._durable} samples are on disk"
            )
            raise self._failure
        try:
            self._write_buffer()
        except (OSError, RuntimeError) as error:  # h5py raises either as HDF5 fails to write
            self._failure = FileWriteError(
                f"{self.partial_path} could not be written ({error}); its first "
                f"{self._durable} samples are on disk"
            )
            raise self._failure from error
        self._durable = self._written

    def _write_buffer(self) -> None:
        samples = self._file["samples"]
        n = self._buffered
        if n:
            block = self._buffer[:n]
            end = self._written + n
            for name, columns in _COLUMNS.items():
                values = np.ascontiguousarray(
                    block[:, columns.start] if name == "time" else block[:, columns]
                )
                _append_rows(samples[name], self._written, values)
            self._written = end
            self._buffered = 0
        if self._events:
            events = self._file["events"]
            end = self._n_events + len(self._events)
            for name, values in (
                ("time", np.array([t for t, _ in self._events])),
                (
                    "name",
                    np.array([s.encode("utf-8") for _, s in self._events], dtype=_EVENT_NAME_DTYPE),
                ),
            ):
                events[name].resize(end, axis=0)
                events[name][self._n_events : end] = values
            self._n_events = end
            self._events.clear()
        # The counts are updated after the data they describe.
        self._file.attrs.modify("n_samples", np.int64(self._written))
        self._file.attrs.modify("n_events", np.int64(self._n_events))
        self._file.flush()

    @property
    def n_samples(self) -> int:
        """Samples recorded so far (written or buffered)."""
        return self._written + self._buffered

    @property
    def durable(self) -> int:
        """Samples written and flushed to the file: on disk, whatever happens to the writer."""
        return self._durable

    @property
    def closed(self) -> bool:
        """Whether the recording is closed (by `close` or `abandon`)."""
        return self._closed

    def close(self) -> None:
        """Write what is buffered, mark the file complete, close it and rename it onto `path`.

        Idempotent.

        Raises
        ------
        InvalidInputError, FileWriteError
            If `path` is no longer a regular file, or the rename fails: the recording is then
            left, complete, at `partial_path`.
        """
        if self._finish(complete=True):
            replace_file(self.partial_path, self.path)

    def abandon(self) -> None:
        """Write what is buffered and close the file as it is, unfinished (``complete`` 0).

        It stays at `partial_path`; `path` is left as it was (idempotent; a no-op after
        `close`).
        """
        self._finish(complete=False)

    def _finish(self, complete: bool) -> bool:
        """Write the buffer, mark the file complete where asked, close it.

        False if it was closed already.
        """
        if self._closed:
            return False
        try:
            if self._failure is not None and not complete:
                return True  # abandoned after a failed write: nothing more can be written
            self._write_block()
            if complete:
                self._file.attrs.modify("closed", _now_iso().ljust(32))
                self._file.attrs.modify("complete", np.int8(1))
                self._file.flush()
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


def _room(path: Path) -> int:
    """Bytes the file at `path` can still grow by: the file system's free space for this
    user, and the process's file size limit (RLIMIT_FSIZE), whichever is less."""
    stats = os.statvfs(path.parent)
    room = stats.f_bavail * stats.f_frsize
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY:
        room = min(room, limit - path.stat().st_size)
    return int(room)


# -- reading ------------------------------------------------------------------------------


def _open(path: Path) -> h5py.File:
    try:
        return h5py.File(path, "r")
    except FileNotFoundError:
        raise
    except OSError as first:
        # A writer that died in SWMR mode leaves the "open for writing" flag set; HDF5 then
        # opens the file only as a SWMR reader. Other damage (a truncated file) is refused
        # here: a SWMR reader would retry unreadable metadata for a long time.
        if "already open for" not in str(first):
            raise FileFormatError(f"{path} is not a readable HDF5 file: {first}") from first
        try:
            access = _swmr_file_access()
            return h5py.File(
                h5f.open(os.fsencode(path), h5f.ACC_RDONLY | h5f.ACC_SWMR_READ, access)
            )
        except OSError as error:
            raise FileFormatError(f"{path} is not a readable HDF5 file: {error}") from error


def _swmr_file_access() -> h5p.PropFAID:
    """File access of a SWMR reader that tries each metadata read `_SWMR_READ_ATTEMPTS` times.

    HDF5's SWMR reader retries a metadata block whose checksum fails 100 times, waiting longer
    each time (a writer may be mid-write): minutes on a damaged file. A file whose writer died
    changes no more. HDF5's ``H5Pset_metadata_read_attempts`` is not in h5py's API: it is
    called in the libhdf5 that h5py loaded; where that is not found, HDF5's default stays.
    """
    access = h5p.create(h5p.FILE_ACCESS)
    access.set_fclose_degree(h5f.CLOSE_STRONG)
    library = _loaded_hdf5()
    if library is not None:
        library.H5Pset_metadata_read_attempts(ctypes.c_int64(access.id), _SWMR_READ_ATTEMPTS)
    return access


def _loaded_hdf5() -> ctypes.CDLL | None:
    """The libhdf5 mapped into this process (h5py's), or None (no /proc, or not found)."""
    try:
        maps = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return None
    for line in maps:
        name = line.split()[-1]  # address, permissions, offset, device, inode[, path]
        if os.path.basename(name).startswith("libhdf5") and "_hl" not in os.path.basename(name):
            try:
                library = ctypes.CDLL(name)
                library.H5Pset_metadata_read_attempts.argtypes = [ctypes.c_int64, ctypes.c_uint]
                return library
            except (OSError, AttributeError):
                return None
    return None


def _attr(group: h5py.Group | h5py.File, name: str, where: str) -> Any:
    if name not in group.attrs:
        raise FileFormatError(f"{where}: missing attribute {name!r}")
    value = group.attrs[name]
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _dataset(group: h5py.Group, name: str, shape: tuple[int | None, ...], where: str) -> NDArray:
    if name not in group or not isinstance(group[name], h5py.Dataset):
        raise FileFormatError(f"{where}: missing dataset {group.name.rstrip('/')}/{name}")
    dataset = group[name]
    if len(dataset.shape) != len(shape) or any(
        want is not None and got != want for got, want in zip(dataset.shape, shape, strict=True)
    ):
        raise FileFormatError(
            f"{where}: dataset {dataset.name} has shape {dataset.shape}, expected "
            f"{tuple('N' if s is None else s for s in shape)}"
        )
    return dataset


def _group(parent: h5py.File, name: str, where: str) -> h5py.Group:
    if name not in parent or not isinstance(parent[name], h5py.Group):
        raise FileFormatError(f"{where}: missing group /{name}")
    return parent[name]


def read_demonstration(path: str | os.PathLike) -> Demonstration:
    """Read a demonstration file written by `DemonstrationWriter`.

    A file whose writer never closed it (a crash) reads back up to its last flush, with
    ``complete`` False.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    FileFormatError
        If the file is not HDF5 (or is damaged), is of another format or an unsupported
        version, lacks a dataset or attribute of the layout, or holds a quaternion whose
        norm is off 1 by more than `hrca.validation.QUATERNION_NORM_TOLERANCE` (nearer 1
        they are normalised).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no demonstration file at {path}")
    with _open(path) as f:
        try:
            return _read(f, str(path))
        except (OSError, KeyError, TypeError, ValueError) as error:
            if isinstance(error, FileFormatError):
                raise
            raise FileFormatError(f"{path} is damaged: {error}") from error


def _read(f: h5py.File, where: str) -> Demonstration:
    found = f.attrs.get("format")
    found = found.decode("utf-8") if isinstance(found, bytes) else found
    if found != FORMAT:
        raise FileFormatError(f"{where} has format {found!r}, expected {FORMAT!r}")
    version = f.attrs.get("version")
    version = version.item() if isinstance(version, np.generic) else version
    if not isinstance(version, (int, np.integer)) or int(version) != VERSION:
        raise FileFormatError(
            f"{where} has version {version!r} of {FORMAT}; this hrca reads [{VERSION}]"
        )
    complete = bool(_attr(f, "complete", where))
    n_samples = int(_attr(f, "n_samples", where))
    n_events = int(_attr(f, "n_events", where))

    samples = _group(f, "samples", where)
    datasets = {
        name: _dataset(samples, name, (None,) if width is None else (None, width), where)
        for name, (width, *_) in _SAMPLE_FIELDS.items()
    }
    lengths = {name: d.shape[0] for name, d in datasets.items()}
    if complete and any(length != n_samples for length in lengths.values()):
        raise FileFormatError(
            f"{where}: n_samples = {n_samples} but the sample datasets hold {lengths}"
        )
    # After a crash a block may have been half written: trust only what n_samples vouches for.
    n = min(n_samples, *lengths.values())
    arrays = {name: np.asarray(d[:n], dtype=np.float64) for name, d in datasets.items()}
    for name in ("T_base_tool_quaternion", "T_base_command_quaternion"):
        arrays[name] = _quaternions(f"/samples/{name}", arrays[name], where)

    events_group = _group(f, "events", where)
    event_times = _dataset(events_group, "time", (None,), where)
    event_names = _dataset(events_group, "name", (None,), where)
    m = min(n_events, event_times.shape[0], event_names.shape[0])
    names = [
        s.decode("utf-8") if isinstance(s, bytes) else str(s) for s in event_names[:m].tolist()
    ]
    events = [(float(t), s) for t, s in zip(event_times[:m].tolist(), names, strict=True)]

    sensor = _group(f, "T_tool_sensor", where)
    T_tool_sensor = _pose(
        _dataset(sensor, "position", (3,), where)[()],
        _dataset(sensor, "quaternion", (4,), where)[()],
        "T_tool_sensor",
        where,
    )
    hole_group = _group(f, "T_base_hole", where)
    hole_positions = _dataset(hole_group, "position", (None, 3), where)[()]
    hole_quaternions = _dataset(hole_group, "quaternion", (None, 4), where)[()]
    hole = None
    if hole_positions.shape[0] and hole_quaternions.shape[0]:
        hole = _pose(hole_positions[0], hole_quaternions[0], "T_base_hole", where)

    gains_group = _group(f, "controller_gains", where)
    gains: dict[str, float | NDArray] = {}
    for name, value in gains_group.attrs.items():
        array = np.asarray(value, dtype=np.float64)
        gains[name] = float(array) if array.ndim == 0 else array

    metadata = {name: _attr(f, name, where) for name in f.attrs}
    metadata["closed"] = str(metadata.get("closed", "")).strip()
    for name in ("robot", "controller", "sensor_frame", "control_frame", "created"):
        _attr(f, name, where)
    return Demonstration(
        times=arrays["time"],
        positions=arrays["T_base_tool_position"],
        quaternions=arrays["T_base_tool_quaternion"],
        joints=arrays["joint_positions"],
        wrench_raw=arrays["wrench_sensor"],
        wrench_control=arrays["wrench_control"],
        commanded_positions=arrays["T_base_command_position"],
        commanded_quaternions=arrays["T_base_command_quaternion"],
        events=events,
        hole=hole,
        T_tool_sensor=T_tool_sensor,
        gains=gains,
        metadata=metadata,
        complete=complete,
    )


def _quaternions(name: str, values: NDArray, where: str) -> NDArray:
    """`values` (..., 4) normalised, or FileFormatError for a norm off 1 (`unit_quaternions`)."""
    try:
        return unit_quaternions(f"{where}: {name}", values)
    except InvalidInputError as error:
        raise FileFormatError(str(error)) from error


def _pose(position: NDArray, quaternion: NDArray, name: str, where: str) -> Pose:
    quaternion = _quaternions(f"/{name}/quaternion", quaternion, where)
    try:
        return Pose(position, quaternion)
    except InvalidInputError as error:
        raise FileFormatError(f"{where}: {name} is not a valid pose: {error}") from error


__all__ = [
    "CONTROLLERS",
    "CONTROL_FRAMES",
    "FORMAT",
    "MAX_EVENT_NAME_BYTES",
    "PARTIAL_SUFFIX",
    "VERSION",
    "Demonstration",
    "DemonstrationWriter",
    "RecordingClosedError",
    "read_demonstration",
]
