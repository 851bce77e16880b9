"""The cell file's ``[pedal]`` table for a pedal whose input events come over a TCP socket on
loopback (kind ``"socket"``; `hrca twin-server` serves one): Linux input_event records
(`hrca.hardware.input_events`), read and debounced as a device's (`EvdevPedal`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Self

from hrca.devices import Clock, Device
from hrca.devices.config import DeviceConfig, register
from hrca.devices.config_table import ConfigTable
from hrca.hardware.input_events import SocketEvents
from hrca.hardware.pedal import EvdevPedal
from hrca.hardware.pedal_config import key_and_debounce


@register
@dataclass(frozen=True)
class SocketPedalConfig(DeviceConfig):
    """A pedal's events served on a socket.

    Parameters
    ----------
    host : str
        Where they are served (127.0.0.1).
    port : int
        The TCP port.
    key : str
        The evdev key name it sends (e.g. ``"KEY_B"``).
    debounce : float
        Bounces closer than this are merged into one press [s].
    """

    ROLE = "pedal"
    KIND = "socket"

    host: str
    port: int
    key: str
    debounce: float

    @classmethod
    def from_table(cls, table: ConfigTable) -> Self:
        """Read ``[pedal]`` with ``kind = "socket"`` (see configs/twin-cell.toml)."""
        key, debounce = key_and_debounce(table)
        return cls(
            host=table.text("host", "127.0.0.1"),
            port=table.integer("port"),
            key=key,
            debounce=debounce,
        )

    def describe(self) -> str:
        """One line naming the pedal."""
        return f"pedal events at {self.host}:{self.port}, key {self.key}"

    def build(self, clock: Clock, built: Mapping[str, Device]) -> EvdevPedal:
        """The pedal, connected to the socket (DeviceError if nothing serves there), not yet
        read."""
        return EvdevPedal(SocketEvents(self.host, self.port), self.key, self.debounce, clock)
