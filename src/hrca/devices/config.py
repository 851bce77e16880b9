"""The typed configuration of one device of a cell, kept next to its driver and registered by
the role it plays and its kind (lerobot-style): the cell file's ``[robot]`` table with
``kind = "melfa"`` is read by the config class registered as ("robot", "melfa").

A driver module defines a `DeviceConfig` subclass with `ROLE`, `KIND`, `from_table` (read
and check the fields, naming the one that is wrong) and `build` (the device, not yet
connected), and decorates it with `register`. Every limit has a sane bound: a value beyond is
a typo or a unit mistake, never a setting (docs/real-cell.md lists the bounds).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import ClassVar, Self

from hrca.devices.config_table import ConfigTable
from hrca.devices.device import Clock, Device
from hrca.errors import FileFormatError

#: The roles a device plays in a cell, in the order they are built (a gripper may need the
#: robot it hangs on).
ROLES = ("robot", "force_torque", "camera", "pedal", "gripper")

#: Fastest tool speed a limit may allow [m/s] (per-cycle steps, the KTC's speed cap).
MAX_TOOL_SPEED = 1.0
#: Fastest turn a limit may allow [rad/s].
MAX_ANGULAR_SPEED = math.pi

_REGISTRY: dict[tuple[str, str], type[DeviceConfig]] = {}


class DeviceConfig(ABC):
    """The configuration of one device, read from its table of the cell file."""

    #: The role it plays (one of `ROLES`) and its kind (the table's ``kind`` field).
    ROLE: ClassVar[str]
    KIND: ClassVar[str]

    @classmethod
    @abstractmethod
    def from_table(cls, table: ConfigTable) -> Self:
        """Read and check the table's fields (the caller has taken ``kind`` and calls
        ``table.finish()``); raises FileFormatError naming a wrong field."""

    @abstractmethod
    def describe(self) -> str:
        """One line naming the device (for reports)."""

    @abstractmethod
    def build(self, clock: Clock, built: Mapping[str, Device]) -> Device:
        """The device, not yet connected, on `clock`; `built` holds the devices of the roles
        before it (e.g. the robot a gripper is driven through)."""


def register(config: type[DeviceConfig]) -> type[DeviceConfig]:
    """Class decorator: make `config` the reader of its (ROLE, KIND)."""
    if config.ROLE not in ROLES:
        raise ValueError(f"{config.__name__}.ROLE must be one of {ROLES}, got {config.ROLE!r}")
    _REGISTRY[(config.ROLE, config.KIND)] = config
    return config


def config_class(role: str, kind: str, table: ConfigTable) -> type[DeviceConfig]:
    """The config class registered for (role, kind); FileFormatError naming the kinds there
    are for the role otherwise."""
    try:
        return _REGISTRY[(role, kind)]
    except KeyError:
        kinds = sorted(k for r, k in _REGISTRY if r == role)
        raise FileFormatError(
            f"{table.file}: {table.field('kind')}: expected one of {kinds}, got {kind!r}"
        ) from None
