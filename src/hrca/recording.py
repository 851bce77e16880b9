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
and handed, in blocks (every `flush_every` samples, 50 by default, i.e. 175 ms at 3.5 ms per
cycle), to the writer's own thread, which writes each block and flushes the file: the
control loop that appends never waits for the disk. The file is written in HDF5's
single-writer/multiple-reader (SWMR) mode, in which the library orders its metadata writes
so that the file on disk is readable at every moment. The root attribute ``n_samples`` (and
``n_events``) says how many rows are valid; it is updated after each block has been
written. A process that dies mid-recording therefore leaves the partial file, which reads
back with every sample up to the last flush, and with ``complete`` False; it loses the
samples not yet handed over and those of the blocks handed over but not yet flushed (the
bound is in `DemonstrationWriter`'s notes). The calibration the episode used is stored with
it, as JSON (``calibration``). Units are SI,
quaternions (w, x, y, z); the reader refuses quaternions whose norm is off 1 by more than
`hrca.validation.QUATERNION_NORM_TOLERANCE`.
"""

from __future__ import annotations

import contextlib
import ctypes
import datetime
import json
import logging
import math
import os
import queue
import resource
import threading
import weakref
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from time import sleep
from types import TracebackType
from typing import Any, Final, NoReturn, Self

import h5py
import numpy as np
from h5py import h5a, h5f, h5p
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
#: How long the writer thread sleeps between a block's HDF5 calls (`_give_way`) [s].
_GIVE_WAY_S: Final = 0.0
_LIBVER: Final = ("v110", "v110")  # SWMR needs ≥ 1.10; capped so HDF5 1.10+ can read it


def _append_rows(dataset_id: h5py.h5d.DatasetID, start: int, values: NDArray) -> None:
    """Grow the dataset along axis 0 and write `values` at row `start`.

    h5py's low-level API: a third of the cost of ``dataset[start:] = values``.
    """
    dataset_id.set_extent((start + values.shape[0], *values.shape[1:]))
    file_space = dataset_id.get_space()
    file_space.select_hyperslab((start,) + (0,) * (values.ndim - 1), values.shape)
    dataset_id.write(h5py.h5s.create_simple(values.shape), file_space, values)


def partial_target(path: Path, overwrite: bool) -> Path:
    """The file a recording of `path` goes to until it is closed, ``NAME.partial`` beside the
    target (a symbolic link at `path` followed), checked.

    Raises
    ------
    InvalidInputError
        If the target or the partial file is not a regular file, the target exists and not
        `overwrite`, or a partial file left by a recording that did not finish is there and
        not `overwrite` (with `overwrite` it will be replaced, and a warning logged).
    """
    target = writable_target(path)
    partial = target.with_name(target.name + PARTIAL_SUFFIX)
    writable_target(partial)
    if target.exists() and not overwrite:
        raise InvalidInputError(f"{path} exists; pass overwrite=True to replace it")
    if partial.exists():
        if not overwrite:
            raise InvalidInputError(
                f"{partial} exists, left by a recording that did not finish "
                "(read it, move it away, or pass overwrite=True to replace it)"
            )
        log.warning("replacing %s, left by a recording that did not finish", partial)
    return partial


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
        The root attributes but ``calibration``: robot, controller, sensor_frame,
        control_frame, created, closed, notes, units, quaternion_order, format, version,
        n_samples, n_events, complete.
    complete : bool
        False if the writer never closed the file (a crash): the data ends at its last flush.
    calibration : dict or None
        The calibration the episode used, as given to the writer (JSON values); None if the
        file records none (or predates the ``calibration`` attribute).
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
    calibration: dict[str, Any] | None = None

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


class RecordingBackloggedError(FileWriteError):
    """The writer thread fell so far behind that the queue of blocks is full (the disk is
    slower than the control loop): the sample whose `append` raised it is not recorded, nor
    is any later one; every sample before it is kept and written when the recording is
    flushed, closed or abandoned.

    ``durable`` is the number of samples on disk when it was raised, ``kept`` the number
    recorded (on disk, queued or buffered).
    """

    def __init__(self, message: str, durable: int, kept: int) -> None:
        super().__init__(message)
        self.durable, self.kept = durable, kept


@dataclass(slots=True)
class _Block:
    """What is handed to the file in one go: sample rows (n, `_ROW_WIDTH`), events, the hole
    if it was set since, and `done`, set once it is on disk (or its write failed)."""

    rows: NDArray
    events: list[tuple[float, str]]
    hole: Pose | None = None
    done: threading.Event | None = None


class _Sink:
    """The file's side of a writer: the only code that touches the h5py file after the
    layout is made. It runs on the writer thread (or, synchronously, on the caller's)."""

    def __init__(
        self,
        file: h5py.File,
        partial_path: Path,
        block_bytes: int,
        pause: Callable[[], object] | None,
    ) -> None:
        self.file, self.partial_path, self.block_bytes = file, partial_path, block_bytes
        #: Called between the HDF5 calls of a block, to give the GIL to the control loop.
        self.pause = pause
        # Opened once: a lookup by name costs more than the write itself (~120 µs).
        self._datasets = {name: file["samples"][name].id for name in _COLUMNS}
        self._counts = [h5a.open(file.id, name) for name in (b"n_samples", b"n_events")]
        self.written = 0  # rows of /samples written
        self.n_events = 0  # rows of /events written
        #: Samples written and flushed; set by the thread, read by the writer (one int: an
        #: assignment is atomic).
        self.durable = 0
        #: The write that failed, once one has: nothing more is written.
        self.failure: FileWriteError | None = None

    def write(self, block: _Block) -> None:
        """Write `block` and flush the file; `durable` then counts its samples.

        Raises
        ------
        FileWriteError
            If the file cannot be written (a full disk, a file size limit): this block is
            not on disk, nothing more is written (`failure` says so to every later call);
            the `durable` samples stay readable.
        """
        if self.failure is not None:
            raise self.failure
        room = _room(self.partial_path)
        if room < ROOM_BLOCKS * self.block_bytes:
            self.fail(
                f"{self.partial_path}: the disk is (almost) full ({room} bytes left, less "
                f"than {ROOM_BLOCKS} blocks); nothing more is written, its first "
                f"{self.durable} samples are on disk"
            )
        try:
            self._write_buffer(block)
        except (OSError, RuntimeError) as error:  # h5py raises either as HDF5 fails to write
            self.fail(
                f"{self.partial_path} could not be written ({error}); its first "
                f"{self.durable} samples are on disk",
                error,
            )
        self.durable = self.written

    def fail(self, message: str, cause: BaseException | None = None) -> NoReturn:
        """Record the failure `message` and raise it."""
        self.failure = FileWriteError(message)
        self.failure.__cause__ = cause
        raise self.failure

    def _write_buffer(self, block: _Block) -> None:
        f, pause = self.file, self.pause or _no_pause
        if block.hole is not None:
            _write_hole(f, block.hole)
        n = block.rows.shape[0]
        if n:
            for name, columns in _COLUMNS.items():
                values = np.ascontiguousarray(
                    block.rows[:, columns.start] if name == "time" else block.rows[:, columns]
                )
                _append_rows(self._datasets[name], self.written, values)
                pause()
            self.written += n
        if block.events:
            events = f["events"]
            end = self.n_events + len(block.events)
            for name, values in (
                ("time", np.array([t for t, _ in block.events])),
                (
                    "name",
                    np.array([s.encode("utf-8") for _, s in block.events], dtype=_EVENT_NAME_DTYPE),
                ),
            ):
                events[name].resize(end, axis=0)
                events[name][self.n_events : end] = values
            self.n_events = end
        # The counts are updated after the data they describe.
        for attribute, count in zip(self._counts, (self.written, self.n_events), strict=True):
            attribute.write(np.array(count, dtype=np.int64))
        pause()
        f.flush()

    def close(self) -> None:
        """Close the file (and what the sink holds open in it)."""
        for attribute in self._counts:
            attribute.close()
        self.file.close()


def _no_pause() -> None:
    pass


def _give_way() -> None:
    """Let another thread take the GIL: a block's HDF5 calls (~50 µs each) hold it, and h5py
    does not release it, so the control loop waiting for it would otherwise wait up to the
    interpreter's switch interval (5 ms)."""
    sleep(_GIVE_WAY_S)


def _serve(blocks: queue.Queue[_Block | None], sink: _Sink) -> None:
    """The writer thread: write each block handed over until None comes.

    It holds no reference to its writer, so a writer dropped without `close` is collected
    (and its finaliser stops the thread).
    """
    while (block := blocks.get()) is not None:
        try:
            if sink.failure is None:  # after a failure the blocks are dropped, `done` set
                sink.write(block)
        except FileWriteError:
            pass  # `sink.failure`: the next append, flush or close raises it
        except Exception as error:  # not a write failure: a bug; say so, and write no more
            log.exception("the writer thread of %s failed", sink.partial_path)
            with contextlib.suppress(FileWriteError):
                sink.fail(
                    f"{sink.partial_path}: the writer thread failed ({error!r}); its first "
                    f"{sink.durable} samples are on disk",
                    error,
                )
        finally:
            if block.done is not None:
                block.done.set()


def _stop(blocks: queue.Queue[_Block | None], thread: threading.Thread) -> None:
    """Stop the writer thread once it has written what is queued, and wait for it (not when
    called on the thread itself, as a finaliser may be)."""
    blocks.put(None)
    if thread is not threading.current_thread():
        thread.join()


def _write_hole(f: h5py.File, T_base_hole: Pose) -> None:
    hole = f["T_base_hole"]
    for name, value in (("position", T_base_hole.position), ("quaternion", T_base_hole.quaternion)):
        hole[name].resize(1, axis=0)
        hole[name][0] = value


def _calibration_text(calibration: Mapping[str, Any] | None) -> str:
    """`calibration` as the JSON text of the root attribute ("" for None)."""
    if calibration is None:
        return ""
    if not isinstance(calibration, Mapping) or not all(isinstance(k, str) for k in calibration):
        raise InvalidInputError(
            f"calibration must be a mapping of str to JSON values, or None, got {calibration!r}"
        )
    try:
        return json.dumps(dict(calibration), allow_nan=False, ensure_ascii=False)
    except (TypeError, ValueError, RecursionError) as error:
        raise InvalidInputError(f"calibration must be JSON-serialisable: {error}") from error


class DemonstrationWriter:
    """Records one demonstration into a new HDF5 file, crash-safely, without writing on the
    caller's thread.

    The recording goes to `partial_path` (the target's name + ``.partial``, in the target's
    folder), which `close` renames onto `path`: an existing file at `path` stays intact until
    then, and after a crash (or `abandon`) the recording is left, readable, under its partial
    name.

    `append` fills a block in memory; a full block (`flush_every` samples) is handed to the
    writer's own thread through a queue of `queue_blocks` blocks, and that thread writes it
    and flushes the file. Only that thread touches the HDF5 file once the layout is made.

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
    calibration : mapping of str to JSON values, optional
        The calibration the episode used (tool load, sensor bias, camera extrinsics, each
        with its date), stored as JSON in the root attribute ``calibration``.
    flush_every : int
        Samples per block: a block is written and the file flushed every that many samples
        (and on `flush` and `close`).
    queue_blocks : int
        Blocks the queue to the writer thread holds (8: 1.4 s of samples at 50 × 3.5 ms).
    backlog_wait : float
        Longest an `append` that fills a block waits for room in a full queue [s] before it
        raises `RecordingBackloggedError`. A writer thread that keeps up never makes a paced
        loop wait; one that appends as fast as it can (a conversion, a test) waits for a
        block to be written (1–3 ms) whenever it is `queue_blocks` ahead.
    background : bool
        Write blocks on the writer thread (the default); False writes them on the caller's
        thread inside `append` (a block then costs that control cycle about 1 ms).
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
    What a crash loses. A process killed mid-recording (SIGKILL) keeps on disk every sample
    of the blocks the thread has flushed, a prefix of what was appended: it loses the
    samples not yet handed over (at most ``flush_every - 1``) and those of the blocks handed
    over but not yet flushed, the one being written and those queued behind it (at most
    ``queue_blocks + 1`` blocks): at most ``(queue_blocks + 2) * flush_every - 1`` samples.
    A thread that keeps up (a block takes 0.5–3 ms to write, a block of 50 samples fills in
    175 ms) has nothing queued when the next block is handed over, so the loss is then at
    most ``2 * flush_every - 1`` samples (349 ms at the defaults): one flush interval, plus
    the block that was being written when the process died. `durable` counts what is on
    disk.

    Use it as a context manager (a block that raises leaves the recording unfinished: as
    `abandon`), or call `close` yourself: the thread is a daemon, stopped and joined by
    `close` and `abandon`, and by a finaliser when a writer is dropped unclosed (what it had
    not handed over is then lost, as in a crash). `append` runs once per control cycle and
    costs a few µs, the hand-over of a block (a 13 kB copy) a few more.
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
        calibration: Mapping[str, Any] | None = None,
        flush_every: int = 50,
        queue_blocks: int = 8,
        backlog_wait: float = 0.1,
        background: bool = True,
        overwrite: bool = False,
    ) -> None:
        for name, value in (("robot", robot), ("sensor_frame", sensor_frame), ("notes", notes)):
            if not isinstance(value, str):
                raise InvalidInputError(f"{name} must be a string, got {value!r}")
        _choice("controller", controller, CONTROLLERS)
        _choice("control_frame", control_frame, CONTROL_FRAMES)
        if not isinstance(T_tool_sensor, Pose):
            raise InvalidInputError(f"T_tool_sensor must be a Pose, got {T_tool_sensor!r}")
        if T_base_hole is not None and not isinstance(T_base_hole, Pose):
            raise InvalidInputError(f"T_base_hole must be a Pose or None, got {T_base_hole!r}")
        for name, count in (("flush_every", flush_every), ("queue_blocks", queue_blocks)):
            if isinstance(count, bool) or not isinstance(count, int) or count < 1:
                raise InvalidInputError(f"{name} must be an integer ≥ 1, got {count!r}")
        if (
            isinstance(backlog_wait, bool)
            or not isinstance(backlog_wait, (int, float))
            or not 0.0 <= backlog_wait < math.inf
        ):
            raise InvalidInputError(
                f"backlog_wait must be a finite number of seconds ≥ 0, got {backlog_wait!r}"
            )
        if not isinstance(background, bool):
            raise InvalidInputError(f"background must be True or False, got {background!r}")
        checked_gains = _check_gains(gains)
        calibration_text = _calibration_text(calibration)

        self.path = Path(path)
        #: Where the recording is until `close` renames it onto `path`.
        self.partial_path = partial_target(self.path, overwrite)
        self._block = flush_every
        self._queue_blocks, self._backlog_wait = queue_blocks, float(backlog_wait)
        self._buffer = np.empty((flush_every, _ROW_WIDTH))
        # Views made once: each append fills one row with a single concatenate.
        self._rows = list(self._buffer)
        self._tails = [row[1:] for row in self._rows]
        self._buffered = 0
        self._handed = 0  # samples handed to the sink
        self._refusal: RecordingBackloggedError | None = None
        self._last_time = -math.inf
        self._events: list[tuple[float, str]] = []  # not yet handed over
        self._hole: Pose | None = None  # set, not yet handed over
        self._closed = False

        make_folder(self.path)
        try:
            file = h5py.File(self.partial_path, "w", libver=_LIBVER)
        except OSError as error:
            raise write_error(self.path, error) from error
        try:
            self._create_layout(
                file,
                robot,
                controller,
                checked_gains,
                T_tool_sensor,
                sensor_frame,
                control_frame,
                notes,
                calibration_text,
            )
            if T_base_hole is not None:
                _write_hole(file, T_base_hole)
            file.swmr_mode = True
            file.flush()
            self._sink = _Sink(
                file, self.partial_path, self._buffer.nbytes, _give_way if background else None
            )
        except BaseException:
            file.close()
            self.partial_path.unlink(missing_ok=True)
            raise
        self._queue: queue.Queue[_Block | None] | None = None
        self._stop: weakref.finalize | None = None
        if background:
            self._queue = queue.Queue(maxsize=queue_blocks)
            thread = threading.Thread(
                target=_serve,
                args=(self._queue, self._sink),
                name=f"hrca-recording {self.path.name}",
                daemon=True,
            )
            thread.start()
            self._thread: threading.Thread | None = thread
            self._stop = weakref.finalize(self, _stop, self._queue, thread)
        else:
            self._thread = None

    # -- layout ---------------------------------------------------------------------------

    def _create_layout(
        self,
        f: h5py.File,
        robot: str,
        controller: str,
        gains: dict[str, float | NDArray],
        T_tool_sensor: Pose,
        sensor_frame: str,
        control_frame: str,
        notes: str,
        calibration: str,
    ) -> None:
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
        f.attrs["calibration"] = calibration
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

    # -- recording ------------------------------------------------------------------------

    def _check_open(self, action: str) -> None:
        if self._closed:
            raise RecordingClosedError(f"cannot {action}: the recording {self.path} is closed")

    def set_hole(self, T_base_hole: Pose) -> None:
        """Set (or replace) the demonstrated hole's pose T_base_hole (base frame).

        Handed to the writer thread at once (written and flushed there); if its queue is
        full, with the next block.

        Raises
        ------
        InvalidInputError
            If `T_base_hole` is not a Pose.
        RecordingClosedError
            After `close`.
        FileWriteError
            If a write has failed (nothing more is written).
        """
        self._check_open("set the hole")
        if not isinstance(T_base_hole, Pose):
            raise InvalidInputError(f"T_base_hole must be a Pose, got {T_base_hole!r}")
        if self._sink.failure is not None:
            raise self._sink.failure
        self._hole = T_base_hole
        if self._queue is None:
            self._hand(self._buffered)
        else:
            with contextlib.suppress(queue.Full):  # then it goes with the next block
                self._hand(self._buffered)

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
        RecordingBackloggedError
            If this sample fills a block and the queue to the writer thread stays full for
            `backlog_wait`: it is not recorded, nor is any later one (every later append
            raises the same); the samples before it are kept.
        FileWriteError
            If a block could not be written (a full disk: see `flush_every`; raised by the
            first call after the writer thread met it): nothing more is written, and every
            later append says so; `durable` says how many samples are on disk.
        """
        if self._closed:
            self._check_open("append")
        if self._refusal is not None:
            raise self._refusal
        if self._sink.failure is not None:
            raise self._sink.failure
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
        if self._buffered + 1 == self._block:
            try:
                self._hand(self._block)
            except queue.Full:
                self._refusal = self._backlogged()
                raise self._refusal from None
        else:
            self._buffered += 1
        self._last_time = row[0]

    def _backlogged(self) -> RecordingBackloggedError:
        kept, durable = self._handed + self._buffered, self._sink.durable
        return RecordingBackloggedError(
            f"{self.partial_path}: the writer thread stayed {self._queue_blocks} blocks of "
            f"{self._block} samples behind for {self._backlog_wait} s (the disk is slower "
            "than the control loop): the "
            f"sample at {self._rows[self._buffered][0]} s is not recorded, nor is any later "
            f"one; {durable} samples are on disk, the other {kept - durable} of the {kept} "
            "recorded are written when the recording is closed or abandoned",
            durable,
            kept,
        )

    def _hand(self, n: int, wait: bool = False) -> None:
        """Hand the first `n` rows of the buffer (all it holds: `_buffered`, or the block it
        fills), with the events and hole not handed yet, to the sink: onto the queue
        (waiting for room and then for the write if `wait`), or, without a thread, write them
        here.

        Raises
        ------
        queue.Full
            If the queue stays full for `backlog_wait` and not `wait` (nothing is handed
            over).
        FileWriteError
            Without a thread, if the write fails; with one, if `wait` and it failed.
        """
        if self._queue is None:
            block = _Block(self._buffer[:n], self._events, self._hole)
            self._events, self._hole = [], None
            self._handed += n
            self._buffered = 0
            self._sink.write(block)  # (the rows are written before the buffer is reused)
            return
        block = _Block(self._buffer[:n].copy(), self._events, self._hole)
        if wait:
            block.done = threading.Event()
            self._queue.put(block)
        else:
            self._queue.put(block, timeout=self._backlog_wait)
        self._events, self._hole = [], None
        self._handed += n
        self._buffered = 0
        if block.done is not None:
            block.done.wait()
            if self._sink.failure is not None:
                raise self._sink.failure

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
        """Write what is buffered (samples, events, the hole) and wait until everything
        recorded is on disk (`durable` then equals `n_samples`).

        It waits for the writer thread (for room in its queue, then for the write): call it
        between control cycles, not in one. After a `RecordingBackloggedError` it still
        writes every sample that was kept.

        Raises
        ------
        RecordingClosedError
            After `close`.
        FileWriteError
            If a write has failed, now or before (`durable` says what is on disk).
        """
        self._check_open("flush")
        if self._sink.failure is not None:
            raise self._sink.failure
        self._hand(self._buffered, wait=True)

    @property
    def n_samples(self) -> int:
        """Samples recorded so far (on disk, queued or buffered)."""
        return self._handed + self._buffered

    @property
    def durable(self) -> int:
        """Samples written and flushed to the file: on disk, whatever happens to the writer.

        Updated by the writer thread after each block; it lags `n_samples` by what is
        buffered and queued.
        """
        return self._sink.durable

    @property
    def closed(self) -> bool:
        """Whether the recording is closed (by `close` or `abandon`)."""
        return self._closed

    def close(self) -> None:
        """Write what is buffered and queued, stop the writer thread, mark the file complete,
        close it and rename it onto `path`.

        Idempotent. After a `RecordingBackloggedError` the file holds every sample kept.

        Raises
        ------
        FileWriteError
            If a write has failed (now or before: the recording is then left, unfinished, at
            `partial_path`).
        InvalidInputError, FileWriteError
            If `path` is no longer a regular file, or the rename fails: the recording is then
            left, complete, at `partial_path`.
        """
        if self._finish(complete=True):
            replace_file(self.partial_path, self.path)

    def abandon(self) -> None:
        """Write what is buffered and queued, stop the writer thread and close the file as it
        is, unfinished (``complete`` 0).

        It stays at `partial_path`; `path` is left as it was (idempotent; a no-op after
        `close`; after a failed write it only stops the thread and closes the file).
        """
        self._finish(complete=False)

    def _finish(self, complete: bool) -> bool:
        """Hand over the rest, stop the thread, mark the file complete where asked, close it.

        False if it was closed already.
        """
        if self._closed:
            return False
        before = self._sink.failure
        try:
            if before is None:
                self._hand(self._buffered, wait=True)
            elif complete:
                raise before
        except FileWriteError as error:
            if complete or error is not before:
                raise
        else:
            if complete:
                self._stop_thread()  # the file is then this thread's
                f = self._sink.file
                f.attrs.modify("closed", _now_iso().ljust(32))
                f.attrs.modify("complete", np.int8(1))
                f.flush()
        finally:
            self._stop_thread()
            self._closed = True
            try:
                self._sink.close()
            except (OSError, RuntimeError):
                if self._sink.failure is None:
                    raise
        return True

    def _stop_thread(self) -> None:
        if self._stop is not None:
            self._stop()  # (a finaliser runs once)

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


def open_for_reading(path: Path) -> h5py.File:
    """An HDF5 file hrca wrote in SWMR mode, opened to read: also one whose writer died
    (`FileFormatError` for other damage; `FileNotFoundError` where there is none)."""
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
    with open_for_reading(path) as f:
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

    calibration = _calibration(f, where)
    metadata = {name: _attr(f, name, where) for name in f.attrs if name != "calibration"}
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
        calibration=calibration,
    )


def _calibration(f: h5py.File, where: str) -> dict[str, Any] | None:
    """The root attribute ``calibration`` (JSON text) as a dict; None if absent or empty."""
    if "calibration" not in f.attrs:
        return None  # a file from before the attribute
    text = _attr(f, "calibration", where)
    if not isinstance(text, str):
        raise FileFormatError(
            f"{where}: the root attribute 'calibration' must be a string of JSON, got {text!r}"
        )
    if not text:
        return None
    try:
        calibration = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as error:  # (nested past Python's stack)
        raise FileFormatError(
            f"{where}: the root attribute 'calibration' is not valid JSON: {error}"
        ) from error
    if not isinstance(calibration, dict):
        raise FileFormatError(
            f"{where}: the root attribute 'calibration' must hold a JSON object, got "
            f"{type(calibration).__name__}"
        )
    return calibration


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
    "RecordingBackloggedError",
    "RecordingClosedError",
    "open_for_reading",
    "partial_target",
    "read_demonstration",
]
