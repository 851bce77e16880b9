"""The cell file's ``[pedal]`` table for a USB foot pedal read through evdev (kind
``"evdev"``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Self

from hrca.devices import Clock, Device
from hrca.devices.config import DeviceConfig, register
from hrca.devices.config_table import ConfigTable
from hrca.hardware.pedal import EvdevPedal


def key_and_debounce(table: ConfigTable) -> tuple[str, float]:
    """A ``[pedal]`` table's ``key`` (an evdev key name, ``"KEY_B"`` by default) and
    ``debounce_s`` [s] (0.05 by default, at most 1), as every pedal kind reads them."""
    key = table.text("key", "KEY_B")
    if not key.startswith(("KEY_", "BTN_")):
        raise table.error("key", "an evdev key name such as 'KEY_B'", key)
    return key, table.number("debounce_s", 0.05, maximum=1.0, why="[s]")


@register
@dataclass(frozen=True)
class EvdevPedalConfig(DeviceConfig):
    """A foot pedal.

    Parameters
    ----------
    device : str
        Its input device path (e.g. under /dev/input/by-id/).
    key : str
        The evdev key name it sends (e.g. ``"KEY_B"``).
    debounce : float
        Bounces closer than this are merged into one press [s].
    grab : bool
        Take the device for hrca alone (no key presses reach other programs).
    """

    ROLE = "pedal"
    KIND = "evdev"

    device: str
    key: str
    debounce: float
    grab: bool

    @classmethod
    def from_table(cls, table: ConfigTable) -> Self:
        """Read ``[pedal]`` (see configs/cell.example.toml)."""
        key, debounce = key_and_debounce(table)
        return cls(
            device=table.text("device"),
            key=key,
            debounce=debounce,
            grab=table.flag("grab", True),
        )

    def describe(self) -> str:
        """One line naming the pedal."""
        return f"{self.device}, key {self.key}"

    def build(self, clock: Clock, built: Mapping[str, Device]) -> EvdevPedal:
        """The pedal, its device opened (DeviceError if it cannot be), not yet read."""
        return EvdevPedal.open(self.device, self.key, self.debounce, self.grab, clock)
