"""The cell file's ``[force_torque]`` table for an ATI Net F/T streaming RDT (kind
``"netft"``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Self

from hrca.devices import Clock, Device
from hrca.devices.config import register
from hrca.devices.config_table import ConfigTable
from hrca.hardware.netft import RDT_PORT, NetFTSensor
from hrca.hardware.wrench_stream_config import StreamedSensorConfig


@register
@dataclass(frozen=True)
class NetFTConfig(StreamedSensorConfig):
    """An ATI Net F/T: the fields of `StreamedSensorConfig`, and these.

    Parameters
    ----------
    counts_per_force, counts_per_torque : float
        Counts per N and per N·m, from the sensor's calibration page.
    """

    KIND = "netft"

    counts_per_force: float
    counts_per_torque: float

    @classmethod
    def from_table(cls, table: ConfigTable) -> Self:
        """Read ``[force_torque]`` (see configs/cell.example.toml)."""
        return cls(
            **cls.stream_fields(table, RDT_PORT),
            counts_per_force=table.number("counts_per_force"),
            counts_per_torque=table.number("counts_per_torque"),
        )

    def describe(self) -> str:
        """One line naming the sensor."""
        return f"Net F/T at {self.host}:{self.port}"

    def build(self, clock: Clock, built: Mapping[str, Device]) -> NetFTSensor:
        """The sensor, not yet connected."""
        return NetFTSensor(
            self.host,
            self.counts_per_force,
            self.counts_per_torque,
            self.rate,
            self.T_tool_sensor,
            self.force_range,
            self.torque_range,
            port=self.port,
            clock=clock,
        )
