"""The cell file: one TOML file (version 1) with a table per device of the cell (``[robot]``,
``[force_torque]``, and optionally ``[camera]``, ``[pedal]``, ``[gripper]``), each read by the
config class its kind is registered as (`hrca.devices.config`), and the tool's load, the KTC's
gains and the safety limits; configs/cell.example.toml documents every field. Loading checks
every field and names the one that is wrong, what was expected and what was given
(`FileFormatError`); unknown fields are errors too (a typo never falls back to a default).

Units are SI and in the field names (``_m``, ``_rad``, ``_deg``, ``_hz``, ``_n``, ``_nm``,
``_kg``, ``_s``); quaternions are (w, x, y, z), of unit norm. The [ktc] and [safety] tables
take the field names of `KTCGains` and `SafetyLimits`. A device table without ``kind`` is of
the kind a version-1 file meant (`DEFAULT_KINDS`).
"""

from __future__ import annotations

import numbers
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from hrca.control.admittance import ControlFrame, KTCGains, SafetyLimits, ToolLoad
from hrca.devices.config import (
    MAX_ANGULAR_SPEED,
    MAX_TOOL_SPEED,
    ROLES,
    DeviceConfig,
    config_class,
)
from hrca.devices.config_table import ConfigTable
from hrca.errors import FileFormatError
from hrca.hardware import (  # noqa: F401  (each registers the kinds of its driver)
    controller_ft_config,
    melfa_config,
    melfa_hand_config,
    netft_config,
    pedal_config,
    realsense_config,
    socket_pedal_config,
)

#: The version of the cell file this module reads.
VERSION = 1
#: Roles a cell must have.
REQUIRED = ("robot", "force_torque")
#: The kind of a device table that names none (a version-1 file's only kind).
DEFAULT_KINDS = {"robot": "melfa", "camera": "realsense", "pedal": "evdev", "gripper": "melfa_hand"}
#: Largest |coordinate| of a workspace corner [m] (the arm's reach is under 1 m).
MAX_WORKSPACE_M = 2.0
#: Largest value of the [safety] limits, with their units.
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
class CellConfig:
    """A whole cell, as read from `path`.

    Parameters
    ----------
    path : Path
        The cell file.
    devices : dict of str to DeviceConfig
        One config per configured role (`hrca.devices.config.ROLES`); robot and force_torque
        always.
    tool : ToolLoad or None
        What hangs below the F/T sensor: mass [kg], centre of mass (3,) [m], sensor frame;
        None where the file gives none (the load measured by ``hrca calibrate tool`` and kept
        in the cell's calibration file is used then: `hrca.cell.calibration.session_tool`).
    ktc : KTCGains
        The KTC's gains.
    safety : SafetyLimits
        The KTC's safety limits.
    tool_name : str or None
        The tool's name (``[tool] name``), which the calibration file records its load for.
    """

    path: Path
    devices: dict[str, DeviceConfig]
    tool: ToolLoad | None
    ktc: KTCGains
    safety: SafetyLimits
    tool_name: str | None = None

    def device(self, role: str) -> DeviceConfig | None:
        """The config of the device playing `role`, or None if the cell has none."""
        return self.devices.get(role)


def load_cell_config(path: str | Path) -> CellConfig:
    """Read and check a cell file.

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
    except UnicodeDecodeError as error:
        raise FileFormatError(f"{path}: not UTF-8 text (a TOML file must be): {error}") from error
    except tomllib.TOMLDecodeError as error:
        raise FileFormatError(f"{path}: not valid TOML: {error}") from error
    root = ConfigTable(data, "", str(path))
    version = root.raw("version")
    if version != VERSION:
        raise root.error("version", f"{VERSION}", version)
    devices = {}
    for role in ROLES:
        table = root.table(role, required=role in REQUIRED)
        if table is not None:
            devices[role] = _device(role, table)
    tool_table = root.table("tool", required=False) or ConfigTable({}, "tool", root.file)
    config = CellConfig(
        path=path,
        devices=devices,
        tool=read_tool(tool_table),
        ktc=_read(root, "ktc", read_ktc),
        safety=_read(root, "safety", read_safety),
        tool_name=tool_table.text("name", None),
    )
    tool_table.finish()
    root.finish()
    return config


def _device(role: str, table: ConfigTable) -> DeviceConfig:
    kind = table.text("kind", DEFAULT_KINDS.get(role, ...))
    config = config_class(role, kind, table).from_table(table)
    table.finish()
    return config


def _read(root: ConfigTable, name: str, read, required: bool = False):
    """`read` the table `name` (an empty one where it is absent and not required)."""
    table = root.table(name, required=required) or ConfigTable({}, name, root.file)
    value = read(table)
    table.finish()
    return value


def read_tool(table: ConfigTable) -> ToolLoad | None:
    """``[tool]``: mass [kg] and centre of mass (3,) [m], sensor frame, of what hangs below the
    sensor; None where the table gives neither (both or none)."""
    if not table.has("mass_kg") and not table.has("centre_of_mass_m"):
        return None
    return ToolLoad(
        table.number("mass_kg", minimum=0.0, open_=False),
        table.vector("centre_of_mass_m", (3,)),
    )


def read_ktc(table: ConfigTable) -> KTCGains:
    """``[ktc]``: the fields of `KTCGains` (omitted ones keep their defaults)."""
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
    return table.built(KTCGains, **values)


def read_safety(table: ConfigTable) -> SafetyLimits:
    """``[safety]``: the fields of `SafetyLimits`, each within `SAFETY_BOUNDS`."""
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
    return SafetyLimits(**values)
