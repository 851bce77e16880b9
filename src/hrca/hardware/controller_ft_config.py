"""The cell file's ``[force_torque]`` table for the F/T sensor read through the robot
controller, which prints ``P_FsCurD`` over TCP (kind ``"controller"``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Self

from hrca.devices import Clock, Device
from hrca.devices.config import register
from hrca.devices.config_table import ConfigTable
from hrca.hardware.controller_ft import MelfaPrintSource
from hrca.hardware.wrench_stream import StreamedForceTorqueSensor
from hrca.hardware.wrench_stream_config import StreamedSensorConfig


@register
@dataclass(frozen=True)
class ControllerFTConfig(StreamedSensorConfig):
    """The controller's F/T sensor: the fields of `StreamedSensorConfig`, and these.

    Parameters
    ----------
    force_scale, torque_scale : float
        Factors from the printed numbers to N and N·m.
    """

    KIND = "controller"

    force_scale: float
    torque_scale: float

    @classmethod
    def from_table(cls, table: ConfigTable) -> Self:
        """Read ``[force_torque]`` (the port is the one the robot program prints to)."""
        return cls(
            **cls.stream_fields(table),
            force_scale=table.number("force_scale", 1.0),
            torque_scale=table.number("torque_scale", 1.0),
        )

    def describe(self) -> str:
        """One line naming the sensor."""
        return f"F/T via the controller at {self.host}:{self.port}"

    def build(self, clock: Clock, built: Mapping[str, Device]) -> StreamedForceTorqueSensor:
        """The sensor, not yet connected."""
        source = MelfaPrintSource(self.host, self.port, self.force_scale, self.torque_scale)
        return StreamedForceTorqueSensor(
            source, self.rate, self.T_tool_sensor, self.force_range, self.torque_range, clock
        )
