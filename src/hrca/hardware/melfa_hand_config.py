"""The cell file's ``[gripper]`` table for the robot hand driven through the Mxt packets' I/O
fields (kind ``"melfa_hand"``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Self

from hrca.devices import Clock, Device
from hrca.devices.config import DeviceConfig, register
from hrca.devices.config_table import ConfigTable
from hrca.errors import DeviceError
from hrca.hardware.melfa import MelfaRobot
from hrca.hardware.melfa_hand import HandSignals, MelfaGripper


@register
@dataclass(frozen=True)
class MelfaHandConfig(DeviceConfig):
    """The hand on the MELFA's tool.

    Parameters
    ----------
    signals : HandSignals
        Its outputs, check inputs and timeout.
    """

    ROLE = "gripper"
    KIND = "melfa_hand"

    signals: HandSignals

    @classmethod
    def from_table(cls, table: ConfigTable) -> Self:
        """Read ``[gripper]`` (see configs/cell.example.toml)."""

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
        return cls(table.built(HandSignals, **values))

    def describe(self) -> str:
        """One line naming the hand."""
        return f"hand with check inputs {self.signals.inputs}"

    def build(self, clock: Clock, built: Mapping[str, Device]) -> MelfaGripper:
        """The hand, driven through the cell's MELFA robot (connect the robot first)."""
        robot = built.get("robot")
        if not isinstance(robot, MelfaRobot):
            raise DeviceError("the MELFA hand is driven through a MELFA robot; the cell has none")
        return MelfaGripper(robot, self.signals)
