"""A dataset of episodes: a folder of demonstrations and assembly runs, and its index.

::

    DATASET/index.json               the index (format "hrca.episodes", version 1)
    DATASET/episode_0000.h5          a demonstration (hrca.demonstration; NAME.partial while
                                     it is recorded, and after a crash)
    DATASET/episode_0000.camera.h5   its camera recording, where there is one
    DATASET/episode_0001/            an assembly run's folder (run.json, insertion.png)
    DATASET/.lock                    locked (flock) while the index is changed

Episodes are numbered from 0 in the order they were added. A number is never reused: a
deleted episode's number stays free, and a re-recorded one keeps its number, so a skill's
record of the episodes it was learned from stays true. Exports number their episodes 0..N−1
in this order.

Crash safety: the index is replaced atomically (`hrca.jsonfile.write_json`) and every change
is announced in it before any file is touched, so each crash leaves a state `recover` can
finish: an episode ``"recording"`` becomes ``"complete"`` or ``"incomplete"`` from what its
file holds (a demonstration whose writer died reads back up to its last flush), or is
dropped if nothing was ever written; one ``"deleting"`` loses its remaining files and its
entry; a ``pending`` re-recording either replaced the old take (it is gone from its own name)
or did not finish, and then the old take stays and the unfinished one becomes an episode of
its own (``"incomplete"``): nothing recorded is thrown away. Trimming only writes the index: the
recorded samples stay as they were, `Episode.demonstration` cuts them.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import logging
import os
import shutil
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final

import numpy as np

from hrca.episodes.camera_recording import camera_path
from hrca.errors import FileFormatError, HrcaError, InvalidInputError
from hrca.files import make_folder
from hrca.jsonfile import read_json, read_json_object, write_json
from hrca.recording import PARTIAL_SUFFIX, Demonstration, read_demonstration

log = logging.getLogger(__name__)

FORMAT: Final = "hrca.episodes"
VERSION: Final = 1
INDEX: Final = "index.json"
KINDS: Final = ("demonstration", "assembly")
STATUSES: Final = ("recording", "complete", "incomplete", "deleting")
#: The task an episode is of unless told otherwise.
DEFAULT_TASK: Final = "insert the bolt into the hole"


class EpisodeNotFoundError(InvalidInputError):
    """An episode number that the dataset does not hold."""


@dataclass(frozen=True)
class Trim:
    """The part of an episode kept: from `start` to `end` [s, the recording's clock].

    `method` is ``"auto"`` (found from the thresholds in `thresholds`) or ``"time"``.
    """

    start: float
    end: float
    method: str
    thresholds: dict[str, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "start_s": self.start,
            "end_s": self.end,
            "method": self.method,
            "thresholds": self.thresholds,
        }


@dataclass(frozen=True)
class Episode:
    """One episode as the index has it.

    Parameters
    ----------
    index : int
        Its number.
    kind : {"demonstration", "assembly"}
    path : Path
        The demonstration file (as it will be named once complete) or the run folder.
    camera : Path or None
        The camera recording beside a demonstration, where there is one.
    status : {"recording", "complete", "incomplete", "deleting"}
    created : str
        When it was added (ISO 8601, UTC).
    task : str
        What was done, in words.
    samples : int
        Samples recorded (a demonstration; 0 for a run).
    duration_s : float
        Length of the recording [s] (untrimmed).
    success : bool or None
        The insertion succeeded (a run's outcome, or a demonstration that ended inserted);
        None where not known.
    trim : Trim or None
        The part kept, if trimmed.
    calibration : dict or None
        The calibration the episode was recorded with.
    notes : str
    """

    index: int
    kind: str
    path: Path
    camera: Path | None
    status: str
    created: str
    task: str
    samples: int = 0
    duration_s: float = 0.0
    success: bool | None = None
    trim: Trim | None = None
    calibration: dict[str, Any] | None = None
    notes: str = ""

    @property
    def file(self) -> Path:
        """The demonstration file to read: its final name, or ``NAME.partial`` where the
        recording never finished."""
        partial = _partial(self.path)
        return partial if not self.path.exists() and partial.exists() else self.path

    @property
    def camera_file(self) -> Path | None:
        """The camera recording to read (final or partial name), None where there is none."""
        if self.camera is None:
            return None
        partial = _partial(self.camera)
        if self.camera.exists():
            return self.camera
        return partial if partial.exists() else None

    def demonstration(self, trimmed: bool = True) -> Demonstration:
        """The demonstration read back, cut to `trim` unless `trimmed` is False.

        Raises
        ------
        InvalidInputError
            If the episode is an assembly run.
        FileNotFoundError, FileFormatError
            As `hrca.recording.read_demonstration`.
        """
        if self.kind != "demonstration":
            raise InvalidInputError(f"episode {self.index} is an assembly run, not a demonstration")
        demo = read_demonstration(self.file)
        if not trimmed or self.trim is None:
            return demo
        return cut(demo, self.trim.start, self.trim.end)

    def to_dict(self, folder: Path) -> dict[str, Any]:
        return {
            "index": self.index,
            "kind": self.kind,
            "path": self.path.relative_to(folder).as_posix(),
            "camera": None if self.camera is None else self.camera.relative_to(folder).as_posix(),
            "status": self.status,
            "created": self.created,
            "task": self.task,
            "samples": self.samples,
            "duration_s": self.duration_s,
            "success": self.success,
            "trim": None if self.trim is None else self.trim.to_dict(),
            "calibration": self.calibration,
            "notes": self.notes,
        }


@dataclass
class NewTake:
    """Where a new recording goes: the demonstration file and its camera recording; after a
    re-recording, whether the new take `replaced` the old one."""

    index: int
    demonstration: Path
    camera: Path
    replaced: bool | None = None


def cut(demo: Demonstration, start: float, end: float) -> Demonstration:
    """`demo` with only its samples (and events) from `start` to `end` [s].

    Raises
    ------
    InvalidInputError
        If that keeps fewer than 3 samples.
    """
    keep = (demo.times >= start) & (demo.times <= end)
    if np.count_nonzero(keep) < 3:
        raise InvalidInputError(
            f"the trim {start:.3f}–{end:.3f} s keeps {np.count_nonzero(keep)} samples of "
            f"{demo.times[0]:.3f}–{demo.times[-1]:.3f} s (at least 3 are needed)"
        )
    arrays = {
        name: getattr(demo, name)[keep]
        for name in (
            "times",
            "positions",
            "quaternions",
            "joints",
            "wrench_raw",
            "wrench_control",
            "commanded_positions",
            "commanded_quaternions",
        )
    }
    events = [(t, name) for t, name in demo.events if start <= t <= end]
    return replace(demo, events=events, **arrays)


def _partial(path: Path) -> Path:
    return path.with_name(path.name + PARTIAL_SUFFIX)


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def _episode(folder: Path, entry: dict[str, Any], where: str) -> Episode:
    """An index entry as an Episode, every field checked (FileFormatError naming it)."""
    try:
        index = entry["index"]
        if isinstance(index, bool) or not isinstance(index, int) or index < 0:
            raise FileFormatError(f"{where}: episode index must be an integer ≥ 0, got {index!r}")
        name = f"{where}: episode {index}"
        kind, status = entry["kind"], entry["status"]
        if kind not in KINDS:
            raise FileFormatError(f"{name}: kind must be one of {list(KINDS)}, got {kind!r}")
        if status not in STATUSES:
            raise FileFormatError(f"{name}: status must be one of {list(STATUSES)}, got {status!r}")
        paths = []
        for field in ("path", "camera"):
            value = entry[field]
            if value is None and field == "camera":
                paths.append(None)
                continue
            relative = Path(value) if isinstance(value, str) else None
            if relative is None or relative.is_absolute() or ".." in relative.parts:
                raise FileFormatError(
                    f"{name}: {field} must be a path inside the dataset, got {value!r}"
                )
            paths.append(folder / relative)
        trim = entry.get("trim")
        if trim is not None:
            trim = Trim(
                float(trim["start_s"]),
                float(trim["end_s"]),
                str(trim["method"]),
                trim.get("thresholds"),
            )
            if not trim.end > trim.start:
                raise FileFormatError(f"{name}: trim must end after it starts, got {trim}")
        success = entry.get("success")
        if success is not None and not isinstance(success, bool):
            raise FileFormatError(f"{name}: success must be true, false or null, got {success!r}")
        calibration = entry.get("calibration")
        if calibration is not None and not isinstance(calibration, dict):
            raise FileFormatError(f"{name}: calibration must be an object, got {calibration!r}")
        return Episode(
            index=index,
            kind=kind,
            path=paths[0],
            camera=paths[1],
            status=status,
            created=str(entry["created"]),
            task=str(entry["task"]),
            samples=int(entry.get("samples", 0)),
            duration_s=float(entry.get("duration_s", 0.0)),
            success=success,
            trim=trim,
            calibration=calibration,
            notes=str(entry.get("notes", "")),
        )
    except KeyError as error:
        raise FileFormatError(f"{where}: an episode lacks the field {error}") from error
    except (TypeError, ValueError) as error:
        if isinstance(error, FileFormatError):
            raise
        raise FileFormatError(f"{where}: a bad episode entry: {error}") from error


class EpisodeDataset:
    """A dataset folder (see the module's docstring), opened with its index recovered.

    Parameters
    ----------
    folder : str or os.PathLike
        The dataset's folder.
    create : bool
        Create the folder and an empty index where there is none (else a missing index is
        an error).

    Raises
    ------
    FileNotFoundError
        If there is no index and not `create`.
    FileFormatError
        If the index is broken (it names what is wrong).
    """

    def __init__(self, folder: str | os.PathLike, create: bool = False) -> None:
        self.folder = Path(folder)
        self.index_path = self.folder / INDEX
        if not self.index_path.exists():
            if not create:
                raise FileNotFoundError(
                    f"{self.folder} is not a dataset of episodes (no {INDEX}); "
                    "record into it first (hrca episodes record) or add files (hrca episodes add)"
                )
            make_folder(self.index_path)
            with self._locked():
                if not self.index_path.exists():
                    self._write({"next_index": 0, "episodes": []})
        with self._locked():
            self._recover()

    # -- the index --------------------------------------------------------------------

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        """Hold the dataset's lock (other processes changing the index wait)."""
        handle = os.open(self.folder / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX)
            yield
        finally:
            os.close(handle)  # (closing releases the lock)

    def _read(self) -> dict[str, Any]:
        document = read_json(self.index_path, FORMAT, {VERSION})
        where = str(self.index_path)
        episodes = document.get("episodes")
        next_index = document.get("next_index")
        if not isinstance(episodes, list) or not all(isinstance(e, dict) for e in episodes):
            raise FileFormatError(f"{where}: episodes must be a list of objects")
        if isinstance(next_index, bool) or not isinstance(next_index, int) or next_index < 0:
            raise FileFormatError(f"{where}: next_index must be an integer ≥ 0, got {next_index!r}")
        numbers = [e.get("index") for e in episodes]
        if len(set(numbers)) != len(numbers):
            raise FileFormatError(f"{where}: an episode number appears twice: {numbers}")
        for entry in episodes:
            _episode(self.folder, entry, where)
            if entry["index"] >= next_index:
                raise FileFormatError(
                    f"{where}: episode {entry['index']} is not below next_index {next_index}"
                )
        return document

    def _write(self, document: dict[str, Any]) -> None:
        write_json(self.index_path, {"format": FORMAT, "version": VERSION, **document})

    def _entry(self, document: dict[str, Any], index: int) -> dict[str, Any]:
        for entry in document["episodes"]:
            if entry["index"] == index:
                return entry
        held = [e["index"] for e in document["episodes"]]
        raise EpisodeNotFoundError(f"{self.folder} holds no episode {index} (it holds {held})")

    def episodes(self) -> list[Episode]:
        """The episodes, in the order of their numbers."""
        where = str(self.index_path)
        return [_episode(self.folder, e, where) for e in self._read()["episodes"]]

    def episode(self, index: int) -> Episode:
        """Episode `index` (EpisodeNotFoundError if there is none)."""
        return _episode(self.folder, self._entry(self._read(), index), str(self.index_path))

    def last(self) -> Episode:
        """The episode of the highest number (EpisodeNotFoundError if there is none)."""
        episodes = self.episodes()
        if not episodes:
            raise EpisodeNotFoundError(f"{self.folder} holds no episode")
        return episodes[-1]

    # -- recovery ---------------------------------------------------------------------

    def _recover(self) -> None:
        """Finish what a crash interrupted (see the module's docstring); under the lock."""
        document = self._read()
        changed = False
        kept = []
        for entry in document["episodes"]:
            if _busy(entry):
                kept.append(entry)
                continue
            if entry["status"] == "deleting":
                self._remove_files(entry)
                log.warning("%s: finished deleting episode %d", self.folder, entry["index"])
                changed = True
                continue
            pending = entry.get("pending")
            if pending is not None:
                adopted = self._settle_rerecording(document, entry, pending)
                if adopted is not None:
                    kept.append(adopted)
                entry.pop("pending")
                entry.pop("owner", None)
                changed = True
            if entry["status"] == "recording":
                entry.pop("owner", None)
                if not self._settle_recording(entry):
                    log.warning(
                        "%s: episode %d was never written; dropped", self.folder, entry["index"]
                    )
                    changed = True
                    continue
                changed = True
            kept.append(entry)
        if changed:
            document["episodes"] = sorted(kept, key=lambda e: e["index"])
            self._write(document)

    def _settle_recording(self, entry: dict[str, Any]) -> bool:
        """Set a ``"recording"`` entry's status and summary from its file; False if there is
        no file at all."""
        episode = _episode(self.folder, entry, str(self.index_path))
        if not episode.path.exists() and not _partial(episode.path).exists():
            return False
        entry.update(_summary(episode))
        return True

    def _settle_rerecording(
        self, document: dict[str, Any], entry: dict[str, Any], pending: dict[str, Any]
    ) -> dict[str, Any] | None:
        """Settle a re-recording that a crash interrupted: returns the unfinished take as a
        new entry (of the next number) where it left one, else None."""
        new = self.folder / pending["path"]
        if new.exists() and _summary_of(new)["status"] == "complete":
            self._swap_in(entry, pending)
            return None
        if not new.exists() and not _partial(new).exists():
            # Swapped in already (the new take has gone from its own name), or never begun.
            episode = _episode(self.folder, entry, str(self.index_path))
            if episode.file.exists():
                entry.update(_summary(episode))
            return None
        adopted = self._adopt(document, pending, entry)
        log.warning(
            "%s: the re-recording of episode %d did not finish; kept the old take, and the "
            "unfinished one as episode %d",
            self.folder,
            entry["index"],
            adopted["index"],
        )
        return adopted

    def _adopt(
        self, document: dict[str, Any], pending: dict[str, Any], like: dict[str, Any]
    ) -> dict[str, Any]:
        """Make the files of an unfinished take an episode of their own (the next number)."""
        number = document["next_index"]
        document["next_index"] = number + 1
        target = self.folder / _demonstration_name(number)
        moves = [(self.folder / pending["path"], target)]
        moves.append((self.folder / pending["camera"], camera_path(target)))
        for source, destination in moves:
            for a, b in ((source, destination), (_partial(source), _partial(destination))):
                if a.exists():
                    os.replace(a, b)
        entry = {
            **{k: v for k, v in like.items() if k not in ("pending", "owner")},
            "index": number,
            "path": target.name,
            "camera": moves[1][1].name,
            "created": _now(),
            "trim": None,
            "notes": f"an unfinished re-recording of episode {like['index']}",
        }
        entry.update(_summary(_episode(self.folder, entry, str(self.index_path))))
        return entry

    def _swap_in(self, entry: dict[str, Any], pending: dict[str, Any]) -> None:
        """Replace an entry's files by its pending (complete) re-recording's."""
        old = _episode(self.folder, entry, str(self.index_path))
        new_camera = self.folder / pending["camera"]
        if new_camera.exists() or _partial(new_camera).exists():
            camera = old.camera or camera_path(old.path)
            for path in (camera, _partial(camera)):
                path.unlink(missing_ok=True)
            os.replace(new_camera if new_camera.exists() else _partial(new_camera), camera)
            entry["camera"] = camera.relative_to(self.folder).as_posix()
        else:
            for path in (old.camera, None if old.camera is None else _partial(old.camera)):
                if path is not None:
                    path.unlink(missing_ok=True)
            entry["camera"] = None
        _partial(old.path).unlink(missing_ok=True)
        os.replace(self.folder / pending["path"], old.path)
        entry["trim"] = None
        entry["created"] = _now()
        entry.update(_summary(_episode(self.folder, entry, str(self.index_path))))

    def _remove_files(self, entry: dict[str, Any]) -> None:
        episode = _episode(self.folder, entry, str(self.index_path))
        if episode.kind == "assembly":
            shutil.rmtree(episode.path, ignore_errors=True)
            return
        for path in (episode.path, episode.camera):
            if path is not None:
                path.unlink(missing_ok=True)
                _partial(path).unlink(missing_ok=True)

    # -- changes ----------------------------------------------------------------------

    @contextlib.contextmanager
    def recording(self, task: str = DEFAULT_TASK, notes: str = "") -> Iterator[NewTake]:
        """Record a new demonstration episode: the block writes its files at the paths it is
        given (`NewTake`); the episode is in the index (``"recording"``) before the block
        starts and settled from its files when the block ends, whether it raises or not (its
        samples, duration and calibration read from the demonstration file).

        The caller may set ``success`` after with `set_success`.
        """
        owner = _owner()
        with self._locked():
            document = self._read()
            number = document["next_index"]
            document["next_index"] = number + 1
            path = self.folder / _demonstration_name(number)
            take = NewTake(number, path, camera_path(path))
            document["episodes"].append(
                {
                    "index": number,
                    "kind": "demonstration",
                    "path": path.name,
                    "camera": take.camera.name,
                    "status": "recording",
                    "created": _now(),
                    "task": task,
                    "calibration": None,
                    "notes": notes,
                    "owner": owner,
                }
            )
            self._write(document)
        try:
            yield take
        finally:
            _ACTIVE.discard(owner["token"])
            with self._locked():
                self._recover()

    @contextlib.contextmanager
    def rerecording(self, index: int) -> Iterator[NewTake]:
        """Record episode `index` again: the new take replaces the old one (keeping its
        number and task, its trim cleared) only if it is complete when the block ends; else
        the old take stays and the unfinished one becomes an episode of its own.

        Raises
        ------
        EpisodeNotFoundError
            If there is no episode `index`.
        InvalidInputError
            If it is an assembly run, or is being recorded now.
        """
        with self._locked():
            document = self._read()
            entry = self._entry(document, index)
            if entry["kind"] != "demonstration":
                raise InvalidInputError(
                    f"episode {index} is an assembly run: it cannot be re-recorded"
                )
            if entry["status"] == "recording" or entry.get("pending"):
                raise InvalidInputError(f"episode {index} is being recorded now")
            name = Path(entry["path"]).stem + ".rerecord"
            pending = {"path": name + ".h5", "camera": camera_path(name + ".h5").name}
            for leftover in (self.folder / pending["path"], self.folder / pending["camera"]):
                if leftover.exists() or _partial(leftover).exists():
                    raise InvalidInputError(f"{leftover} exists: move it away first")
            owner = _owner()
            entry["pending"], entry["owner"] = pending, owner
            self._write(document)
        take = NewTake(index, self.folder / pending["path"], self.folder / pending["camera"])
        try:
            yield take
        finally:
            _ACTIVE.discard(owner["token"])
            complete = take.demonstration.exists() and (
                _summary_of(take.demonstration)["status"] == "complete"
            )
            with self._locked():
                self._recover()
            take.replaced = complete

    def add_demonstration(
        self,
        source: str | os.PathLike,
        task: str = DEFAULT_TASK,
        camera: str | os.PathLike | None = None,
    ) -> Episode:
        """Copy the demonstration file `source` (and its camera recording) into the dataset
        as a new episode.

        Raises
        ------
        FileNotFoundError, FileFormatError
            If `source` is not a readable demonstration.
        """
        read_demonstration(source)  # refuse anything but a demonstration before copying
        with self.recording(task) as take:
            shutil.copyfile(source, _partial(take.demonstration))
            os.replace(_partial(take.demonstration), take.demonstration)
            if camera is not None:
                shutil.copyfile(camera, take.camera)
        return self.episode(take.index)

    def add_run(self, run_folder: str | os.PathLike, task: str = DEFAULT_TASK) -> Episode:
        """Copy an assembly run's folder (run.json, …) into the dataset as a new episode.

        Raises
        ------
        FileNotFoundError, FileFormatError
            If `run_folder` holds no readable run.json of format hrca.assembly.run.
        """
        source = Path(run_folder)
        run = read_json_object(source / "run.json")
        if run.get("format") != "hrca.assembly.run":
            raise FileFormatError(
                f"{source / 'run.json'} is not an assembly run (format {run.get('format')!r})"
            )
        with self._locked():
            document = self._read()
            number = document["next_index"]
            document["next_index"] = number + 1
            target = self.folder / f"episode_{number:04d}"
            entry = {
                "index": number,
                "kind": "assembly",
                "path": target.name,
                "camera": None,
                "status": "recording",
                "created": _now(),
                "task": task,
            }
            document["episodes"].append(entry)
            self._write(document)
            shutil.copytree(source, target)
            entry["status"] = "complete"
            entry["success"] = bool(run.get("success")) if "success" in run else None
            self._write(document)
        return self.episode(number)

    def delete(self, index: int) -> None:
        """Delete episode `index` and its files (its number is not reused).

        Raises
        ------
        EpisodeNotFoundError
            If there is no episode `index`.
        InvalidInputError
            If it is being recorded now.
        """
        with self._locked():
            document = self._read()
            entry = self._entry(document, index)
            if entry["status"] == "recording" or entry.get("pending"):
                raise InvalidInputError(f"episode {index} is being recorded now: not deleted")
            entry["status"] = "deleting"
            self._write(document)
            self._remove_files(entry)
            document["episodes"].remove(entry)
            self._write(document)

    def set_trim(self, index: int, trim: Trim | None) -> Episode:
        """Keep only `trim` of demonstration episode `index` (None: all of it again).

        Raises
        ------
        EpisodeNotFoundError, InvalidInputError
            If there is no such demonstration, or the trim keeps fewer than 3 samples.
        """
        with self._locked():
            document = self._read()
            entry = self._entry(document, index)
            episode = _episode(self.folder, entry, str(self.index_path))
            if trim is not None:
                cut(episode.demonstration(trimmed=False), trim.start, trim.end)
            entry["trim"] = None if trim is None else trim.to_dict()
            self._write(document)
        return self.episode(index)

    def update(self, index: int, **fields: Any) -> Episode:
        """Set `success`, `task` or `notes` of episode `index`."""
        allowed = {"success", "task", "notes"}
        if not set(fields) <= allowed:
            raise InvalidInputError(f"only {sorted(allowed)} can be set, got {sorted(fields)}")
        with self._locked():
            document = self._read()
            self._entry(document, index).update(fields)
            self._write(document)
        return self.episode(index)


#: The recordings this process has under way (their owner tokens).
_ACTIVE: set[str] = set()


def _owner() -> dict[str, Any]:
    """Who records an episode now: this process, and a token of this recording."""
    token = uuid.uuid4().hex
    _ACTIVE.add(token)
    return {"pid": os.getpid(), "token": token}


def _busy(entry: dict[str, Any]) -> bool:
    """Whether an entry's recording is still under way: in this process, or in another one
    that is alive (a process that died leaves it to `recover`)."""
    owner = entry.get("owner")
    if not isinstance(owner, dict):
        return False
    if owner.get("token") in _ACTIVE:
        return True
    pid = owner.get("pid")
    if not isinstance(pid, int) or pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, someone else's
        return True
    return True


def _demonstration_name(number: int) -> str:
    return f"episode_{number:04d}.h5"


def _summary(episode: Episode) -> dict[str, Any]:
    """Status, samples, duration and calibration of a demonstration episode from its file."""
    if episode.kind != "demonstration":
        return {"status": "complete"}
    return _summary_of(episode.file)


def _summary_of(path: Path) -> dict[str, Any]:
    try:
        demo = read_demonstration(path)
    except (OSError, FileFormatError, HrcaError) as error:
        log.warning("%s cannot be read: %s", path, error)
        return {"status": "incomplete", "samples": 0, "duration_s": 0.0}
    duration = float(demo.times[-1] - demo.times[0]) if len(demo) > 1 else 0.0
    return {
        "status": "complete" if demo.complete else "incomplete",
        "samples": len(demo),
        "duration_s": duration,
        "calibration": demo.calibration,
    }
