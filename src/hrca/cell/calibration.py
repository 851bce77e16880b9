"""The cell's calibration, kept beside the cell file: the tool's load, the sensor's bias and
the camera's extrinsics, each with the date it was measured (ISO 8601, UTC), the evidence it
came from and the cell file as it was then (path, modification time, sha256). One versioned
JSON document (format ``hrca.cell.calibration``, version 1; docs/file-formats.md) at
`calibration_path` (``configs/cell.toml`` → ``configs/cell.calibration.json``).

Which tool load a session uses (`session_tool`): the cell file's ``[tool]`` mass and centre of
mass where it gives them (what the person wrote for the cell wins; ``hrca check`` warns where
a measurement disagrees), else the stored calibration's, if it was measured for the same
tool (`cell_tool_id`).
"""

from __future__ import annotations

import datetime
import hashlib
import json
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrca.cell.config import CellConfig
from hrca.cell.devices import CellDevices
from hrca.control.admittance import SafetyLimits, ToolLoad
from hrca.control.tool_calibration import (
    StaticReadings,
    ToolLoadFit,
    calibration_tilts,
    fit_tool_load,
    measure_static_poses,
    tilted_poses,
)
from hrca.errors import FileFormatError, HrcaError, InvalidInputError
from hrca.geometry import Pose
from hrca.jsonfile import JsonDocument
from hrca.validation import finite_array, unit_quaternions

#: What a tool's identity was taken from: the cell file's ``[tool] name``, a fingerprint of
#: its ``[tool]`` table (no name), or the twin (no cell file).
TOOL_ID_SOURCES = ("name", "fingerprint", "twin")
#: The ways a camera's extrinsics are known.
CAMERA_METHODS = ("charuco", "cell file")


def calibration_path(cell_file: str | Path) -> Path:
    """Where the calibration of the cell of `cell_file` is kept: beside it, named
    ``<stem>.calibration.json``."""
    cell_file = Path(cell_file)
    return cell_file.with_name(f"{cell_file.stem}.calibration.json")


def utc_now() -> str:
    """Now, as ISO 8601 in UTC to the second (``2026-12-22T10:30:00+00:00``)."""
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def parse_date(where: str, value: Any) -> datetime.datetime:
    """An ISO 8601 date with a UTC offset of zero.

    Raises
    ------
    InvalidInputError
        Naming `where`, for anything else.
    """
    expected = "an ISO 8601 date in UTC (e.g. '2026-12-22T10:30:00+00:00')"
    if not isinstance(value, str):
        raise InvalidInputError(f"{where} must be {expected}, got {value!r}")
    try:
        date = datetime.datetime.fromisoformat(value)
    except ValueError as error:
        raise InvalidInputError(f"{where} must be {expected}, got {value!r}") from error
    if date.utcoffset() != datetime.timedelta(0):
        raise InvalidInputError(f"{where} must be {expected}, got {value!r}")
    return date


def age_seconds(measured: str, now: datetime.datetime | None = None) -> float:
    """How long ago [s] the date `measured` (ISO 8601, UTC) was."""
    now = now or datetime.datetime.now(datetime.UTC)
    return (now - parse_date("measured", measured)).total_seconds()


@dataclass(frozen=True)
class CellFileStamp:
    """The cell file as a calibration found it: its path, its modification time (ISO 8601,
    UTC) and the sha256 of its bytes (hex)."""

    path: str
    modified: str
    sha256: str

    @classmethod
    def of(cls, cell_file: str | Path) -> CellFileStamp:
        """The stamp of `cell_file` now.

        Raises
        ------
        FileFormatError
            If it cannot be read.
        """
        cell_file = Path(cell_file)
        try:
            data = cell_file.read_bytes()
            modified = cell_file.stat().st_mtime
        except OSError as error:
            raise FileFormatError(f"cannot read the cell file {cell_file}: {error}") from error
        date = datetime.datetime.fromtimestamp(modified, datetime.UTC)
        return cls(
            str(cell_file), date.isoformat(timespec="seconds"), hashlib.sha256(data).hexdigest()
        )

    def to_dict(self) -> dict[str, str]:
        return {"path": self.path, "modified": self.modified, "sha256": self.sha256}

    @classmethod
    def from_dict(cls, where: str, document: Any) -> CellFileStamp | None:
        if document is None:
            return None
        document = _object(where, document)
        sha = _text(where, document, "sha256")
        if len(sha) != 64 or any(c not in "0123456789abcdef" for c in sha):
            raise InvalidInputError(f"{where}.sha256 must be 64 lower-case hex digits, got {sha!r}")
        modified = _text(where, document, "modified")
        parse_date(f"{where}.modified", modified)
        return cls(_text(where, document, "path"), modified, sha)


def cell_tool_id(config: CellConfig) -> tuple[str, str]:
    """The identity of the cell's tool now and what it was taken from: ``[tool] name`` where
    the cell file gives one (``"name"``), else ``sha256:`` and 16 hex digits of the ``[tool]``
    table's content (``"fingerprint"``; any edit of the table, the mass included, changes it).

    Raises
    ------
    FileFormatError
        If the cell file cannot be read.
    """
    if config.tool_name is not None:
        return config.tool_name, "name"
    try:
        data = tomllib.loads(Path(config.path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise FileFormatError(f"cannot read the cell file {config.path}: {error}") from error
    table = json.dumps(data.get("tool", {}), sort_keys=True, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(table.encode()).hexdigest()[:16], "fingerprint"


@dataclass(frozen=True)
class ToolCalibration:
    """The tool's load as measured: the date, mass [kg], centre of mass (3,) [m] and the
    sensor bias (6,) [N, N·m] (sensor frame) fitted with it, the K static poses used
    (T_base_tool, the sensor's orientations (K, 4) w, x, y, z, base frame) and the K mean
    wrenches (K, 6) [N, N·m] read there, the fit's rms residual (force [N], torque [N·m]),
    the tool it is the load of (`cell_tool_id`) and the cell file at the time."""

    measured: str
    mass: float
    centre_of_mass: NDArray
    bias: NDArray
    T_base_tool: tuple[Pose, ...]
    q_base_sensor: NDArray
    wrenches: NDArray
    rms_force: float
    rms_torque: float
    tool_id: str
    tool_id_source: str
    cell_file: CellFileStamp | None = None

    @classmethod
    def from_fit(
        cls,
        fit: ToolLoadFit,
        readings: StaticReadings,
        tool_id: tuple[str, str],
        cell_file: CellFileStamp | None,
        measured: str | None = None,
    ) -> ToolCalibration:
        """The record of `fit` from `readings`, measured now (or at `measured`)."""
        return cls(
            measured or utc_now(),
            float(fit.load.mass),
            np.asarray(fit.load.centre_of_mass, dtype=float),
            np.asarray(fit.bias, dtype=float),
            tuple(readings.T_base_tool),
            np.asarray(readings.q_base_sensor, dtype=float),
            np.asarray(readings.wrenches, dtype=float),
            fit.rms_force,
            fit.rms_torque,
            *tool_id,
            cell_file,
        )

    @property
    def load(self) -> ToolLoad:
        return ToolLoad(self.mass, self.centre_of_mass.copy())

    def to_dict(self) -> dict[str, Any]:
        return {
            "measured": self.measured,
            "mass_kg": self.mass,
            "centre_of_mass_m": self.centre_of_mass.tolist(),
            "bias_n_nm": self.bias.tolist(),
            "poses": [
                {"T_base_tool": pose.to_dict(), "q_base_sensor_wxyz": q.tolist(), "wrench_n_nm": w}
                for pose, q, w in zip(
                    self.T_base_tool, self.q_base_sensor, self.wrenches.tolist(), strict=True
                )
            ],
            "residual": {"rms_force_n": self.rms_force, "rms_torque_nm": self.rms_torque},
            "tool_id": self.tool_id,
            "tool_id_source": self.tool_id_source,
            "cell_file": None if self.cell_file is None else self.cell_file.to_dict(),
        }

    @classmethod
    def from_dict(cls, document: Any) -> ToolCalibration:
        where = "tool"
        document = _object(where, document)
        measured = _date(where, document)
        mass = _number(where, document, "mass_kg", minimum=0.0)
        poses = document.get("poses")
        if not isinstance(poses, list) or len(poses) < 3:
            raise InvalidInputError(f"{where}.poses must be a list of ≥ 3 poses, got {poses!r}")
        tools, quaternions, wrenches = [], [], []
        for k, pose in enumerate(poses):
            at = f"{where}.poses[{k}]"
            pose = _object(at, pose)
            tools.append(_pose(at, pose, "T_base_tool"))
            quaternions.append(
                unit_quaternions(f"{at}.q_base_sensor_wxyz", _get(at, pose, "q_base_sensor_wxyz"))
            )
            wrenches.append(finite_array(f"{at}.wrench_n_nm", _get(at, pose, "wrench_n_nm"), (6,)))
        residual = _object(f"{where}.residual", _get(where, document, "residual"))
        source = _text(where, document, "tool_id_source")
        if source not in TOOL_ID_SOURCES:
            raise InvalidInputError(
                f"{where}.tool_id_source must be one of {TOOL_ID_SOURCES}, got {source!r}"
            )
        return cls(
            measured,
            mass,
            _vector(where, document, "centre_of_mass_m", 3),
            _vector(where, document, "bias_n_nm", 6),
            tuple(tools),
            np.array(quaternions),
            np.array(wrenches),
            _number(f"{where}.residual", residual, "rms_force_n", minimum=0.0),
            _number(f"{where}.residual", residual, "rms_torque_nm", minimum=0.0),
            _text(where, document, "tool_id"),
            source,
            CellFileStamp.from_dict(f"{where}.cell_file", _get(where, document, "cell_file")),
        )


@dataclass(frozen=True)
class BiasCalibration:
    """The sensor's latest bias (6,) [N, N·m] (sensor frame) with its date, the tool pose it
    was taken at (T_base_tool) and the cell file at the time."""

    measured: str
    bias: NDArray
    T_base_tool: Pose
    cell_file: CellFileStamp | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "measured": self.measured,
            "bias_n_nm": self.bias.tolist(),
            "T_base_tool": self.T_base_tool.to_dict(),
            "cell_file": None if self.cell_file is None else self.cell_file.to_dict(),
        }

    @classmethod
    def from_dict(cls, document: Any) -> BiasCalibration:
        where = "bias"
        document = _object(where, document)
        return cls(
            _date(where, document),
            _vector(where, document, "bias_n_nm", 6),
            _pose(where, document, "T_base_tool"),
            CellFileStamp.from_dict(f"{where}.cell_file", _get(where, document, "cell_file")),
        )


@dataclass(frozen=True)
class CameraCalibration:
    """The camera's extrinsics: T_base_camera (optical frame in the base frame) with its date,
    how it was found (`CAMERA_METHODS`), the views it came from (JSON objects: per image its
    name, the board's pose in the camera, and the robot's pose where the board was on it;
    none for the cell file's), its residuals (name with units → value, e.g.
    ``rms_reprojection_px``) and the cell file at the time."""

    measured: str
    T_base_camera: Pose
    method: str
    views: tuple[dict[str, Any], ...] = ()
    residual: dict[str, float] = field(default_factory=dict)
    cell_file: CellFileStamp | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "measured": self.measured,
            "T_base_camera": self.T_base_camera.to_dict(),
            "method": self.method,
            "views": list(self.views),
            "residual": dict(self.residual),
            "cell_file": None if self.cell_file is None else self.cell_file.to_dict(),
        }

    @classmethod
    def from_dict(cls, document: Any) -> CameraCalibration:
        where = "camera"
        document = _object(where, document)
        method = _text(where, document, "method")
        if method not in CAMERA_METHODS:
            raise InvalidInputError(
                f"{where}.method must be one of {CAMERA_METHODS}, got {method!r}"
            )
        views = _get(where, document, "views")
        if not isinstance(views, list):
            raise InvalidInputError(f"{where}.views must be a list, got {views!r}")
        for k, view in enumerate(views):
            _object(f"{where}.views[{k}]", view)
        residual = _object(f"{where}.residual", _get(where, document, "residual"))
        return cls(
            _date(where, document),
            _pose(where, document, "T_base_camera"),
            method,
            tuple(views),
            {name: _number(f"{where}.residual", residual, name) for name in residual},
            CellFileStamp.from_dict(f"{where}.cell_file", _get(where, document, "cell_file")),
        )


@dataclass
class CellCalibration(JsonDocument):
    """A cell's calibration (each part optional): `tool`, `bias`, `camera`. Saved as format
    ``hrca.cell.calibration`` version 1 (docs/file-formats.md); loading checks every field
    and names the one that is wrong (FileFormatError)."""

    tool: ToolCalibration | None = None
    bias: BiasCalibration | None = None
    camera: CameraCalibration | None = None

    FORMAT = "hrca.cell.calibration"

    @classmethod
    def for_cell(cls, cell_file: str | Path) -> CellCalibration | None:
        """The calibration kept beside `cell_file` (None where there is none).

        Raises
        ------
        FileFormatError
            If the file is there but bad.
        """
        path = calibration_path(cell_file)
        return cls.load(path) if path.exists() else None

    def with_(self, **parts: Any) -> CellCalibration:
        """A copy with some parts replaced (``tool=``, ``bias=``, ``camera=``)."""
        return replace(self, **parts)

    def latest_bias(self) -> tuple[NDArray, str] | None:
        """The newer of the stored biases (6,) [N, N·m] (the tare's or the tool fit's) and its
        date; None where neither is stored."""
        found = [(p.bias, p.measured) for p in (self.bias, self.tool) if p is not None]
        if not found:
            return None
        return max(found, key=lambda item: parse_date("measured", item[1]))

    def for_session(self) -> dict[str, Any]:
        """What a session records of the calibration it ran with (JSON-serialisable): the
        tool's mass [kg], centre of mass (3,) [m] and bias (6,) [N, N·m] with its date and
        tool_id, the latest bias with its date, and T_base_camera with its date and method;
        None for a part not stored."""
        tool = bias = camera = None
        if self.tool is not None:
            tool = {
                "measured": self.tool.measured,
                "mass_kg": self.tool.mass,
                "centre_of_mass_m": self.tool.centre_of_mass.tolist(),
                "bias_n_nm": self.tool.bias.tolist(),
                "tool_id": self.tool.tool_id,
                "tool_id_source": self.tool.tool_id_source,
            }
        latest = self.latest_bias()
        if latest is not None:
            bias = {"measured": latest[1], "bias_n_nm": latest[0].tolist()}
        if self.camera is not None:
            camera = {
                "measured": self.camera.measured,
                "T_base_camera": self.camera.T_base_camera.to_dict(),
                "method": self.camera.method,
            }
        return {
            "format": self.FORMAT,
            "version": self.VERSION,
            "tool": tool,
            "bias": bias,
            "camera": camera,
        }

    def to_dict(self) -> dict[str, Any]:
        """The documented JSON form (docs/file-formats.md)."""
        return {
            "format": self.FORMAT,
            "version": self.VERSION,
            "tool": None if self.tool is None else self.tool.to_dict(),
            "bias": None if self.bias is None else self.bias.to_dict(),
            "camera": None if self.camera is None else self.camera.to_dict(),
        }

    @classmethod
    def from_dict(cls, document: dict[str, Any]) -> CellCalibration:
        """Inverse of `to_dict`.

        Raises
        ------
        InvalidInputError
            Naming the bad or missing field.
        """
        unknown = sorted(set(document) - {"format", "version", "tool", "bias", "camera"})
        if unknown:
            raise InvalidInputError(f"unknown field {unknown[0]!r} (misspelt?)")
        parts = {"tool": ToolCalibration, "bias": BiasCalibration, "camera": CameraCalibration}
        return cls(
            **{
                name: None if document.get(name) is None else part.from_dict(document[name])
                for name, part in parts.items()
            }
        )


def session_tool(config: CellConfig, calibration: CellCalibration | None) -> tuple[ToolLoad, str]:
    """The tool load a session on the cell of `config` uses, and where it came from: the cell
    file's ``[tool]`` where it gives a mass (``"cell file"``), else the stored calibration's
    if it is of the same tool (``"calibration of <date>"``).

    Raises
    ------
    HrcaError
        If neither gives one, or the stored one is of another tool.
    """
    if config.tool is not None:
        return config.tool, "cell file"
    if calibration is None or calibration.tool is None:
        raise HrcaError(
            f"{config.path}: [tool] gives no mass_kg and no tool load is calibrated "
            f"({calibration_path(config.path)}): run `hrca calibrate tool --config "
            f"{config.path}` or give [tool] mass_kg and centre_of_mass_m"
        )
    tool_id, _ = cell_tool_id(config)
    if calibration.tool.tool_id != tool_id:
        raise HrcaError(
            f"the calibrated tool load is of tool {calibration.tool.tool_id!r}, the cell file's "
            f"tool is now {tool_id!r}: run `hrca calibrate tool --config {config.path}` again"
        )
    return calibration.tool.load, f"calibration of {calibration.tool.measured}"


#: The tool's default turn at each calibration pose [rad] (25°).
TOOL_TILT = float(np.radians(25.0))


def calibrate_tool(
    devices: CellDevices,
    tool_id: tuple[str, str],
    cell_file: CellFileStamp | None = None,
    limits: SafetyLimits | None = None,
    n_poses: int = 6,
    angle: float = TOOL_TILT,
    settle: float = 1.0,
    samples: int = 200,
) -> tuple[ToolCalibration, BiasCalibration]:
    """Measure the tool's load on connected `devices`: `n_poses` ≥ 3 static poses with the
    tool turned by `angle` [rad] about its own point from where it is
    (`calibration_tilts`), reached slowly along straight lines within `limits`, `settle` [s]
    there and `samples` cycles averaged (`measure_static_poses`), then fitted
    (`fit_tool_load`); the robot ends where it started. Returns the tool's entry (for
    `tool_id`, see `cell_tool_id`) and the bias found with it (taken at the start pose).

    Raises
    ------
    InvalidInputError
        For fewer than 3 poses, poses outside the workspace, or poses too alike to fit.
    HrcaError
        If the robot refuses a step (it holds) or the sensor reads broken values.
    """
    robot, sensor = devices.robot, devices.sensor
    start = robot.state().tool
    poses = tilted_poses(start, calibration_tilts(n_poses, angle))
    readings = measure_static_poses(robot, sensor, poses, limits, settle=settle, samples=samples)
    fit = fit_tool_load(readings.q_base_sensor, readings.wrenches)
    tool = ToolCalibration.from_fit(fit, readings, tool_id, cell_file)
    return tool, BiasCalibration(tool.measured, tool.bias.copy(), start, cell_file)


def camera_from_cell_file(config: CellConfig) -> CameraCalibration:
    """The cell file's camera extrinsics (``[camera.T_base_camera]``) as the camera's entry,
    method ``"cell file"``, dated now.

    Raises
    ------
    HrcaError
        If the cell has no camera or its table gives no T_base_camera.
    """
    camera = config.device("camera")
    T_base_camera = getattr(camera, "T_base_camera", None)
    if T_base_camera is None:
        raise HrcaError(f"{config.path}: no [camera] with a T_base_camera to record")
    return CameraCalibration(
        utc_now(), T_base_camera, "cell file", cell_file=CellFileStamp.of(config.path)
    )


def session_record(
    calibration: CellCalibration | None, load: ToolLoad, source: str
) -> dict[str, Any]:
    """What a session records of the calibration it ran with (the demonstration file's
    ``calibration``): `for_session` of `calibration` (its parts None where there is none) and
    ``tool_used``: the load the session compensates (mass [kg], centre of mass (3,) [m]) and
    where it came from (`source`)."""
    record = (calibration or CellCalibration()).for_session()
    record["tool_used"] = {
        "mass_kg": float(load.mass),
        "centre_of_mass_m": np.asarray(load.centre_of_mass, dtype=float).tolist(),
        "source": source,
    }
    return record


def session_calibration(config: CellConfig) -> tuple[ToolLoad, dict[str, Any]]:
    """The tool load a session on the cell of `config` uses (`session_tool`, with the
    calibration kept beside the cell file, if any) and the record of the calibration it runs
    with (`session_record`).

    Raises
    ------
    HrcaError
        As `session_tool`; FileFormatError for a bad calibration file.
    """
    calibration = CellCalibration.for_cell(config.path)
    load, source = session_tool(config, calibration)
    return load, session_record(calibration, load, source)


def _get(where: str, document: dict[str, Any], name: str) -> Any:
    if name not in document:
        raise InvalidInputError(f"{where}.{name} is missing")
    return document[name]


def _object(where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InvalidInputError(f"{where} must be a JSON object, got {value!r}")
    return value


def _text(where: str, document: dict[str, Any], name: str) -> str:
    value = _get(where, document, name)
    if not isinstance(value, str) or not value:
        raise InvalidInputError(f"{where}.{name} must be a non-empty string, got {value!r}")
    return value


def _date(where: str, document: dict[str, Any]) -> str:
    value = _get(where, document, "measured")
    parse_date(f"{where}.measured", value)
    return value


def _number(where: str, document: dict[str, Any], name: str, minimum: float | None = None) -> float:
    value = _get(where, document, name)
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise InvalidInputError(f"{where}.{name} must be a finite number, got {value!r}")
    if minimum is not None and value < minimum:
        raise InvalidInputError(f"{where}.{name} must be ≥ {minimum:g}, got {value!r}")
    return float(value)


def _vector(where: str, document: dict[str, Any], name: str, n: int) -> NDArray:
    return finite_array(f"{where}.{name}", _get(where, document, name), (n,))


def _pose(where: str, document: dict[str, Any], name: str) -> Pose:
    at = f"{where}.{name}"
    value = _object(at, _get(where, document, name))
    position = finite_array(f"{at}.position", _get(at, value, "position"), (3,))
    quaternion = unit_quaternions(f"{at}.quaternion_wxyz", _get(at, value, "quaternion_wxyz"))
    return Pose(position, quaternion)
