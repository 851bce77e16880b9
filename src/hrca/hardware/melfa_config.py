"""The cell file's ``[robot]`` table for a MELFA arm under Mxt (kind ``"melfa"``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Self

import numpy as np

from hrca.devices import Clock, Device
from hrca.devices.config import MAX_ANGULAR_SPEED, MAX_TOOL_SPEED, DeviceConfig, register
from hrca.devices.config_table import ConfigTable
from hrca.hardware.melfa import ControllerType, MelfaRobot
from hrca.hardware.mxt import MXT_PORT

#: Largest joint limit [deg], either way.
MAX_JOINT_LIMIT_DEG = 360.0


@register
@dataclass(frozen=True)
class MelfaConfig(DeviceConfig):
    """A MELFA arm's link and limits.

    Parameters
    ----------
    host : str
        Controller address.
    port : int
        Controller UDP port.
    controller : ControllerType
        Controller family (sets the period).
    max_step : (float, float)
        Largest commanded move per cycle [m], [rad] (≤ 1 m/s and π rad/s at the cycle).
    max_joint_step : float
        Largest joint move per cycle [rad].
    max_lost : int
        Replies lost in a row that stop the robot.
    joint_limits : tuple of 6 (lower, upper)
        Joint limits [rad] (written in degrees in the file, ``joint_limits_deg``).
    program_stiffness : tuple of 6 floats, optional
        Stiffness [N/m ×3, N·m/rad ×3] of the compliance the robot program sets up (None:
        none; stiffness mode is then refused).
    """

    ROLE = "robot"
    KIND = "melfa"

    host: str
    port: int
    controller: ControllerType
    max_step: tuple[float, float]
    max_joint_step: float
    max_lost: int
    joint_limits: tuple[tuple[float, float], ...]
    program_stiffness: tuple[float, ...] | None

    @classmethod
    def from_table(cls, table: ConfigTable) -> Self:
        """Read ``[robot]`` (see configs/cell.example.toml)."""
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
        at_speed = f"({MAX_TOOL_SPEED:g} m/s at the {cycle})"
        at_turn = f"({MAX_ANGULAR_SPEED:.3g} rad/s at the {cycle})"
        return cls(
            host=table.text("host"),
            port=table.integer("port", MXT_PORT),
            controller=controller,
            max_step=(
                table.number("max_step_m", maximum=step, why=at_speed),
                table.number("max_step_rad", maximum=turn, why=at_turn),
            ),
            max_joint_step=table.number("max_joint_step_rad", 0.01, maximum=turn, why=at_turn),
            max_lost=table.integer("max_lost", 5, 1, 100),
            joint_limits=tuple((float(a), float(b)) for a, b in np.radians(degrees)),
            program_stiffness=None if stiffness is None else tuple(stiffness.tolist()),
        )

    @property
    def period(self) -> float:
        """The control period [s]."""
        return self.controller.period

    def describe(self) -> str:
        """One line naming the robot."""
        return f"MELFA {self.controller.value} at {self.host}"

    def build(self, clock: Clock, built: Mapping[str, Device]) -> MelfaRobot:
        """The robot, not yet connected."""
        return MelfaRobot(
            self.host,
            np.array(self.joint_limits),
            port=self.port,
            controller=self.controller,
            max_step=self.max_step,
            max_joint_step=self.max_joint_step,
            max_lost=self.max_lost,
            program_stiffness=self.program_stiffness,
            clock=clock,
        )
