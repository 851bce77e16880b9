"""The configuration of a real cell: one TOML file (version 1) with the robot, the F/T sensor,
the tool, the camera, the pedal, the gripper, the KTC gains and the safety limits;
configs/cell.example.toml documents every field. Loading validates every field and names the
one that is wrong, what was expected and what was given (`FileFormatError`); unknown fields
are errors too (a typo never falls back to a default silently).

Units are SI and in the field names (``_m``, ``_rad``, ``_deg``, ``_hz``, ``_n``, ``_nm``,
``_kg``, ``_s``); quaternions are (w, x, y, z), of unit norm (to
`hrca.validation.QUATERNION_NORM_TOLERANCE`). The [ktc] and [safety] tables take the field
names of `KTCGains` and `SafetyLimits` (SI, as documented there).

Every limit is bounded by what is physically sane for a cobot cell (docs/real-cell.md lists
the bounds): a value beyond is a typo or a unit mistake, never a setting.
"""

from __future__ import annotations

import math
import numbers
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from hrca.control.admittance import (
    AdmittanceController,
    ControlFrame,
    KTCGains,
    SafetyLimits,
    ToolLoad,
)
from hrca.devices import Clock
from hrca.errors import FileFormatError, HrcaError, InvalidInputError
from hrca.geometry import Pose
from hrca.hardware.clock import WallClock
from hrca.hardware.controller_ft import MelfaPrintSource
from hrca.hardware.melfa import ControllerType, MelfaRobot
from hrca.hardware.melfa_hand import HandSignals, MelfaGripper
from hrca.hardware.netft import RDT_PORT, NetFTSensor
from hrca.hardware.pedal import EvdevPedal
from hrca.hardware.realsense import RealSenseCamera
from hrca.hardware.wrench_stream import StreamedForceTorqueSensor
from hrca.validation import unit_quaternions

#: The version of the cell file this module reads.
VERSION = 1
FT_KINDS = ("netft", "controller")

#: Fastest tool speed a limit may allow [m/s]: bounds robot.max_step_m (per cycle) and
#: safety.speed.
MAX_TOOL_SPEED = 1.0
#: Fastest turn a limit may allow [rad/s]: bounds robot.max_step_rad and
#: robot.max_joint_step_rad (per cycle) and safety.angular_speed.
MAX_ANGULAR_SPEED = math.pi
#: Largest joint limit [deg], either way.
MAX_JOINT_LIMIT_DEG = 360.0
#: Largest |coordinate| of a workspace corner [m] (the arm's reach is under 1 m).
MAX_WORKSPACE_M = 2.0
#: Largest value of the other [safety] limits, with their units.
SAFETY_BOUNDS = {
    "speed": (MAX_TOOL_SPEED, "m/s"),
    "angular_speed": (MAX_ANGULAR_SPEED, "rad/s"),
    "acceleration": (10.0, "m/s²"),
    "angular_acceleration": (50.0, "rad/s²"),
    "force_limit": (300.0, "N"),
    "torque_limit": (50.0, "N·m"),
    "max_age": (0.1, "s"),
}


@dataclass(frozen=True)
class RobotConfig:
    """[robot]: controller address, type (period), per-cycle step limits [m], [rad], lost
    replies in a row that stop it, joint limits (6, 2) [rad], and the stiffness (6,) of the
    compliance the robot program sets up (None: none)."""

    host: str
    port: int
    controller: ControllerType
    max_step: tuple[float, float]
    max_joint_step: float
    max_lost: int
    joint_limits: tuple[tuple[float, float], ...]
    program_stiffness: tuple[float, ...] | None


@dataclass(frozen=True)
class ForceTorqueConfig:
    """[force_torque]: kind ("netft": ATI Net F/T over RDT; "controller": P_FsCurD printed by
    the robot program over TCP), address, sample rate [Hz], range [N], [N·m], the sensor frame
    in the tool frame, counts per N and N·m (netft), scale factors to N and N·m
    (controller)."""

    kind: str
    host: str
    port: int
    rate: float
    force_range: float
    torque_range: float
    T_tool_sensor: Pose
    counts_per_force: float | None
    counts_per_torque: float | None
    force_scale: float
    torque_scale: float


@dataclass(frozen=True)
class ToolConfig:
    """[tool]: mass [kg] and centre of mass (3,) [m] in the sensor frame of what hangs below
    the sensor."""

    mass: float
    centre_of_mass: tuple[float, float, float]

    def load(self) -> ToolLoad:
        """The KTC's tool load."""
        return ToolLoad(self.mass, np.array(self.centre_of_mass))


@dataclass(frozen=True)
class CameraConfig:
    """[camera]: a camera serial or a recording to play back, frame rate [Hz], and the colour
    optical frame in the robot base frame."""

    serial: str | None
    recording: Path | None
    fps: int
    T_base_camera: Pose


@dataclass(frozen=True)
class PedalConfig:
    """[pedal]: input device path, key name, debounce interval [s], and whether to grab it."""

    device: str
    key: str
    debounce: float
    grab: bool


@dataclass(frozen=True)
class CellConfig:
    """A whole cell, as read from `path`; camera, pedal and gripper are None when not
    configured."""

    path: Path
    robot: RobotConfig
    force_torque: ForceTorqueConfig
    tool: ToolConfig
    ktc: KTCGains
    safety: SafetyLimits
    camera: CameraConfig | None
    pedal: PedalConfig | None
    gripper: HandSignals | None = None


class _Table:
    """A TOML table being read: every field taken is checked; `finish` rejects the rest."""

    def __init__(self, data: Any, where: str, file: str) -> None:
        self.where, self.file = where, file
        if not isinstance(data, dict):
            raise self.error("", "a table", data)
        self.data = dict(data)

    def field(self, name: str) -> str:
        return f"{self.where}.{name}".strip(".") if name else self.where

    def error(self, name: str, expected: str, given: Any) -> FileFormatError:
        return FileFormatError(
            f"{self.file}: {self.field(name)}: expected {expected}, got {given!r}"
        )

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = ...) -> Any:
        if name not in self.data:
            if default is ...:
                raise self.error(name, "a value (the field is required)", "nothing")
            return default
        return self.data.pop(name)

    def text(self, name: str, default: Any = ...) -> Any:
        value = self.raw(name, default)
        if value is not default and (not isinstance(value, str) or not value):
            raise self.error(name, "a non-empty string", value)
        return value

    def number(
        self,
        name: str,
        default: Any = ...,
        minimum: float = 0.0,
        open_: bool = True,
        maximum: float = math.inf,
        why: str = "",
    ):
        """A number > `minimum` (≥ where not `open_`) and ≤ `maximum`; `why` explains the
        bound in the message (e.g. its units)."""
        value = self.raw(name, default)
        if value is default:
            return value
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
        ok = ok and math.isfinite(value) and (value > minimum if open_ else value >= minimum)
        if not ok or value > maximum:
            expected = f"a finite number {'>' if open_ else '≥'} {minimum:g}"
            if math.isfinite(maximum):
                expected += f" and ≤ {maximum:g}"
            raise self.error(name, expected + (f" {why}" if why else ""), value)
        return float(value)

    def integer(self, name: str, default: Any = ..., low: int = 1, high: int = 65535):
        value = self.raw(name, default)
        if value is default:
            return value
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.error(name, f"an integer in {low}…{high}", value)
        return value

    def flag(self, name: str, default: Any = ...):
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, "true or false", value)
        return value

    def choice(self, name: str, options: tuple[str, ...], default: Any = ...):
        value = self.raw(name, default)
        if value not in options:
            raise self.error(name, "one of " + ", ".join(repr(o) for o in options), value)
        return value

    def vector(self, name: str, shape: tuple[int, ...], default: Any = ...):
        value = self.raw(name, default)
        if value is default:
            return value
        wanted = " × ".join(str(n) for n in shape)
        try:
            array = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.error(name, f"an array of {wanted} numbers", value) from None
        flat = np.array(value, dtype=object).ravel()
        if (
            array.shape != shape
            or not np.all(np.isfinite(array))
            or any(isinstance(v, bool) for v in flat)
        ):
            raise self.error(name, f"an array of {wanted} finite numbers", value)
        return array

    def table(self, name: str, required: bool = True) -> _Table | None:
        if not required and name not in self.data:
            return None
        return _Table(self.raw(name), f"{self.where}.{name}".strip("."), self.file)

    def pose(self, name: str) -> Pose:
        table = self.table(name)
        assert table is not None
        position = table.vector("position_m", (3,))
        quaternion = table.vector("quaternion_wxyz", (4,), np.array([1.0, 0.0, 0.0, 0.0]))
        try:
            quaternion = unit_quaternions(table.field("quaternion_wxyz"), quaternion)
        except InvalidInputError as error:
            raise FileFormatError(f"{self.file}: {error}") from error
        table.finish()
        return Pose(position, quaternion)

    def finish(self) -> None:
        if self.data:
            name = sorted(self.data)[0]
            raise self.error(name, "no such field (misspelt?)", self.data[name])


def _robot(table: _Table) -> RobotConfig:
    degrees = table.vector("joint_limits_deg", (6, 2))
    for joint, (lower, upper) in enumerate(degrees.tolist(), start=1):
        if not lower < upper or max(abs(lower), abs(upper)) > MAX_JOINT_LIMIT_DEG:
            expected = (
                f"J{joint} as [lower, upper] [deg] with lower < upper, within "
                f"±{MAX_JOINT_LIMIT_DEG:g}°"
            )
            raise table.error("joint_limits_deg", expected, [lower, upper])
    stiffness = table.vector("program_stiffness", (6,), None)
    if stiffness is not None and np.any(stiffness <= 0):
        raise table.error("program_stiffness", "6 numbers > 0", stiffness.tolist())
    controller = ControllerType(table.choice("controller", ("CR800", "Q")))
    period = controller.period
    cycle = f"{1e3 * period:g} ms cycle of a {controller.value}"
    step = MAX_TOOL_SPEED * period
    turn = MAX_ANGULAR_SPEED * period
    config = RobotConfig(
        host=table.text("host"),
        port=table.integer("port", 10000),
        controller=controller,
        max_step=(
            table.number(
                "max_step_m", maximum=step, why=f"({MAX_TOOL_SPEED:g} m/s at the {cycle})"
            ),
            table.number(
                "max_step_rad", maximum=turn, why=f"({MAX_ANGULAR_SPEED:.3g} rad/s at the {cycle})"
            ),
        ),
        max_joint_step=table.number(
            "max_joint_step_rad",
            0.01,
            maximum=turn,
            why=f"({MAX_ANGULAR_SPEED:.3g} rad/s at the {cycle})",
        ),
        max_lost=table.integer("max_lost", 5, 1, 100),
        joint_limits=tuple((float(a), float(b)) for a, b in np.radians(degrees)),
        program_stiffness=None if stiffness is None else tuple(stiffness.tolist()),
    )
    table.finish()
    return config


def _force_torque(table: _Table) -> ForceTorqueConfig:
    kind = table.choice("kind", FT_KINDS)
    netft = kind == "netft"
    config = ForceTorqueConfig(
        kind=kind,
        host=table.text("host"),
        port=table.integer("port", RDT_PORT if netft else ...),
        rate=table.number("rate_hz", minimum=10.0, open_=False, maximum=10000.0, why="[Hz]"),
        force_range=table.number("force_range_n", maximum=10000.0, why="[N]"),
        torque_range=table.number("torque_range_nm", maximum=1000.0, why="[N·m]"),
        T_tool_sensor=table.pose("T_tool_sensor"),
        counts_per_force=table.number("counts_per_force") if netft else None,
        counts_per_torque=table.number("counts_per_torque") if netft else None,
        force_scale=1.0 if netft else table.number("force_scale", 1.0),
        torque_scale=1.0 if netft else table.number("torque_scale", 1.0),
    )
    table.finish()
    return config


def _tool(table: _Table) -> ToolConfig:
    config = ToolConfig(
        mass=table.number("mass_kg", minimum=0.0, open_=False),
        centre_of_mass=tuple(table.vector("centre_of_mass_m", (3,)).tolist()),
    )
    table.finish()
    return config


def _camera(table: _Table) -> CameraConfig:
    serial = table.text("serial", None)
    recording = table.text("recording", None)
    if (serial is None) == (recording is None):
        raise table.error("serial", "either serial or recording (not both)", [serial, recording])
    if recording is not None:
        recording = Path(recording)
        if not recording.is_absolute():
            recording = Path(table.file).parent / recording
    config = CameraConfig(
        serial=serial,
        recording=recording,
        fps=table.integer("fps", 30, 1, 300),
        T_base_camera=table.pose("T_base_camera"),
    )
    table.finish()
    return config


def _pedal(table: _Table) -> PedalConfig:
    key = table.text("key", "KEY_B")
    if not key.startswith(("KEY_", "BTN_")):
        raise table.error("key", "an evdev key name such as 'KEY_B'", key)
    config = PedalConfig(
        device=table.text("device"),
        key=key,
        debounce=table.number("debounce_s", 0.05, maximum=1.0, why="[s]"),
        grab=table.flag("grab", True),
    )
    table.finish()
    return config


def _gripper(table: _Table) -> HandSignals:
    def signal(name: str, default: Any = ...) -> int | None:
        value = table.raw(name, default)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 65535:
            raise table.error(name, "a signal number in 0…65535", value)
        return value

    values = {
        "open_output": signal("open_output"),
        "close_output": signal("close_output"),
        "opened_input": signal("opened_input", None),
        "closed_input": signal("closed_input", None),
        "timeout": table.number("timeout_s", 2.0, maximum=30.0, why="[s]"),
    }
    table.finish()
    try:
        return HandSignals(**values)
    except HrcaError as error:
        raise FileFormatError(f"{table.file}: {table.where}: {error}") from error


def _ktc(table: _Table) -> KTCGains:
    defaults = KTCGains()
    values: dict[str, Any] = {}
    for item in fields(KTCGains):
        default = getattr(defaults, item.name)
        if item.name == "dofs":
            dofs = table.raw("dofs", list(default))
            if not isinstance(dofs, list) or len(dofs) != 6:
                raise table.error("dofs", "6 booleans (x, y, z, rx, ry, rz)", dofs)
            if not all(isinstance(d, bool) for d in dofs):
                raise table.error("dofs", "6 booleans (x, y, z, rx, ry, rz)", dofs)
            values["dofs"] = tuple(dofs)
        elif item.name == "frame":
            frame = table.choice("frame", ("base", "tool"), default.name.lower())
            values["frame"] = ControlFrame[frame.upper()]
        elif item.name == "cutoff_hz":
            cutoff = table.raw("cutoff_hz", default)
            if cutoff != "none" and (
                isinstance(cutoff, bool) or not isinstance(cutoff, numbers.Real) or cutoff <= 0
            ):
                raise table.error("cutoff_hz", "a number > 0 [Hz] or 'none'", cutoff)
            values["cutoff_hz"] = None if cutoff == "none" else float(cutoff)
        elif isinstance(default, tuple):
            vector = table.vector(item.name, (len(default),), np.array(default, dtype=float))
            values[item.name] = tuple(float(v) for v in vector)
        else:
            values[item.name] = table.number(item.name, default)
    table.finish()
    try:
        return KTCGains(**values)
    except HrcaError as error:
        raise FileFormatError(f"{table.file}: {table.where}: {error}") from error


def _safety(table: _Table) -> SafetyLimits:
    defaults = SafetyLimits()
    values: dict[str, Any] = {}
    for item in fields(SafetyLimits):
        if item.name == "workspace":
            box = table.vector("workspace", (2, 3), np.array(defaults.workspace))
            if np.any(box[0] >= box[1]) or np.any(np.abs(box) > MAX_WORKSPACE_M):
                expected = (
                    "[lower corner, upper corner] [m] with lower < upper, within "
                    f"±{MAX_WORKSPACE_M:g} m of the base"
                )
                raise table.error("workspace", expected, box.tolist())
            values["workspace"] = tuple(tuple(corner) for corner in box.tolist())
        else:
            largest, units = SAFETY_BOUNDS[item.name]
            values[item.name] = table.number(
                item.name, getattr(defaults, item.name), maximum=largest, why=f"[{units}]"
            )
    table.finish()
    return SafetyLimits(**values)


def load_cell_config(path: str | Path) -> CellConfig:
    """Read and validate a cell file.

    Raises
    ------
    FileFormatError
        If the file cannot be read, is not TOML, has another version, or a field is
        missing, unknown or wrong (the message names it, what was expected and what was
        given).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise FileFormatError(f"cannot read the cell file {path}: {error}") from error
    except tomllib.TOMLDecodeError as error:
        raise FileFormatError(f"{path}: not valid TOML: {error}") from error
    root = _Table(data, "", str(path))
    version = root.raw("version")
    if version != VERSION:
        raise root.error("version", f"{VERSION}", version)
    config = CellConfig(
        path=path,
        robot=_robot(root.table("robot")),
        force_torque=_force_torque(root.table("force_torque")),
        tool=_tool(root.table("tool")),
        ktc=_ktc(root.table("ktc", required=False) or _Table({}, "ktc", str(path))),
        safety=_safety(root.table("safety", required=False) or _Table({}, "safety", str(path))),
        camera=_optional(root, "camera", _camera),
        pedal=_optional(root, "pedal", _pedal),
        gripper=_optional(root, "gripper", _gripper),
    )
    root.finish()
    return config


def _optional(root: _Table, name: str, read):
    table = root.table(name, required=False)
    return None if table is None else read(table)


def build_robot(config: CellConfig, clock: Clock | None = None) -> MelfaRobot:
    """The MELFA robot of the cell (not yet connected)."""
    robot = config.robot
    return MelfaRobot(
        robot.host,
        np.array(robot.joint_limits),
        port=robot.port,
        controller=robot.controller,
        max_step=robot.max_step,
        max_joint_step=robot.max_joint_step,
        max_lost=robot.max_lost,
        program_stiffness=robot.program_stiffness,
        clock=clock,
    )


def build_sensor(config: CellConfig, clock: Clock | None = None) -> StreamedForceTorqueSensor:
    """The F/T sensor of the cell (not yet connected)."""
    ft = config.force_torque
    if ft.kind == "netft":
        assert ft.counts_per_force is not None
        assert ft.counts_per_torque is not None
        return NetFTSensor(
            ft.host,
            ft.counts_per_force,
            ft.counts_per_torque,
            ft.rate,
            ft.T_tool_sensor,
            ft.force_range,
            ft.torque_range,
            port=ft.port,
            clock=clock,
        )
    source = MelfaPrintSource(ft.host, ft.port, ft.force_scale, ft.torque_scale)
    return StreamedForceTorqueSensor(
        source, ft.rate, ft.T_tool_sensor, ft.force_range, ft.torque_range, clock
    )


def build_camera(config: CellConfig, clock: Clock | None = None) -> RealSenseCamera | None:
    """The camera of the cell (not yet connected), or None if none is configured."""
    camera = config.camera
    if camera is None:
        return None
    return RealSenseCamera(
        camera.serial, camera.recording, camera.fps, camera.T_base_camera, clock=clock
    )


def build_pedal(config: CellConfig, clock: Clock | None = None) -> EvdevPedal | None:
    """The pedal of the cell (its device opened, not yet read), or None if none is
    configured. Raises DeviceError if the device cannot be opened."""
    pedal = config.pedal
    if pedal is None:
        return None
    return EvdevPedal.open(pedal.device, pedal.key, pedal.debounce, pedal.grab, clock)


def build_gripper(config: CellConfig, robot: MelfaRobot) -> MelfaGripper | None:
    """The robot hand of the cell on `robot`'s link (connect the robot first), or None if
    none is configured."""
    if config.gripper is None:
        return None
    return MelfaGripper(robot, config.gripper)


@dataclass
class CellDevices:
    """The devices of a cell, sharing one clock; camera and pedal may be absent."""

    clock: Clock
    robot: MelfaRobot
    sensor: StreamedForceTorqueSensor
    camera: RealSenseCamera | None
    pedal: EvdevPedal | None


def build_devices(config: CellConfig, clock: Clock | None = None) -> CellDevices:
    """All devices of the cell on one clock (wall clock by default), not yet connected."""
    clock = clock or WallClock()
    return CellDevices(
        clock,
        build_robot(config, clock),
        build_sensor(config, clock),
        build_camera(config, clock),
        build_pedal(config, clock),
    )


def build_controller(config: CellConfig) -> AdmittanceController:
    """The KTC of the cell: its gains, limits, tool load, sensor frame and robot period."""
    return AdmittanceController(
        config.ktc,
        config.safety,
        config.robot.controller.period,
        config.force_torque.T_tool_sensor,
        config.tool.load(),
    )
