"""What the cell file says of every streamed F/T sensor (the ``[force_torque]`` fields that
`NetFTConfig` and `ControllerFTConfig` share)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hrca.devices.config import DeviceConfig
from hrca.devices.config_table import ConfigTable
from hrca.geometry import Pose


@dataclass(frozen=True)
class StreamedSensorConfig(DeviceConfig):
    """A streamed wrist F/T sensor.

    Parameters
    ----------
    host : str
        Where the stream comes from.
    port : int
        Its port.
    rate : float
        Sample rate [Hz].
    force_range, torque_range : float
        The sensor's range [N], [N·m]; a reading at it is saturated.
    T_tool_sensor : Pose
        The sensor frame in the tool frame.
    """

    ROLE = "force_torque"

    host: str
    port: int
    rate: float
    force_range: float
    torque_range: float
    T_tool_sensor: Pose

    @staticmethod
    def stream_fields(table: ConfigTable, port: Any = ...) -> dict[str, Any]:
        """The shared fields read from `table`, by field name.

        Parameters
        ----------
        table : ConfigTable
            The ``[force_torque]`` table.
        port : int, optional
            The default port (none: the table must give it).
        """
        return {
            "host": table.text("host"),
            "port": table.integer("port", port),
            "rate": table.number("rate_hz", minimum=10.0, open_=False, maximum=1e4, why="[Hz]"),
            "force_range": table.number("force_range_n", maximum=1e4, why="[N]"),
            "torque_range": table.number("torque_range_nm", maximum=1e3, why="[N·m]"),
            "T_tool_sensor": table.pose("T_tool_sensor"),
        }
