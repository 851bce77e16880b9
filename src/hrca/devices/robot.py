"""The robot: a position-controlled 6-DoF arm commanded with an absolute tool pose every
cycle, its modes and its measured state."""

from __future__ import annotations

import enum
from abc import abstractmethod
from dataclasses import dataclass

from numpy.typing import NDArray

from hrca.devices.device import Device
from hrca.geometry import Pose


class RobotMode(enum.Enum):
    """How the robot follows commanded poses."""

    #: Stiff joint servos track the commanded pose (as the MELFA does by default).
    POSITION = "position"
    #: A Cartesian spring of settable diagonal stiffness pulls the tool towards the commanded
    #: pose, so contact deflects it (compliance control).
    STIFFNESS = "stiffness"


@dataclass(frozen=True)
class RobotState:
    """One measurement: time [s], measured tool pose (base frame), joint positions (6,) [rad]
    and joint velocities (6,) [rad/s]."""

    time: float
    tool: Pose
    joints: NDArray
    joint_velocities: NDArray


class Robot(Device):
    """A position-controlled 6-DoF arm, commanded with an absolute tool pose every cycle."""

    @property
    @abstractmethod
    def period(self) -> float:
        """Control period [s] (3.5 ms on a MELFA CR800 controller)."""

    @property
    @abstractmethod
    def joint_limits(self) -> NDArray:
        """Joint limits (6, 2) [rad]: lower and upper."""

    @abstractmethod
    def state(self) -> RobotState:
        """The latest measurement."""

    @abstractmethod
    def command(self, T_base_tool: Pose) -> RobotState:
        """Send the tool pose for the next cycle and wait for that cycle to end.

        Raises
        ------
        UnreachablePoseError
            If the pose cannot be reached from where the robot is in one cycle (outside the
            workspace, past a joint limit, or farther than the per-cycle step limit); the
            robot then holds where it is.
        """

    @abstractmethod
    def set_mode(self, mode: RobotMode, stiffness: NDArray | None = None) -> None:
        """Switch between position and stiffness control. stiffness (6,): diagonal Cartesian
        stiffness in the tool frame, (kx, ky, kz) [N/m] and (krx, kry, krz) [N·m/rad]."""

    @abstractmethod
    def hold(self) -> RobotState:
        """Stop: hold the measured pose (position mode) and return the state."""


class RobotProxy(Robot):
    """A robot standing in for `robot`, passing everything through: the base of what stands
    between a session and the robot (a STOP latch, a monitor), which override what they
    change."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot

    @property
    def period(self) -> float:
        return self.robot.period

    @property
    def joint_limits(self) -> NDArray:
        return self.robot.joint_limits

    def connect(self) -> None:
        self.robot.connect()

    def close(self) -> None:
        self.robot.close()

    def state(self) -> RobotState:
        return self.robot.state()

    def command(self, T_base_tool: Pose) -> RobotState:
        return self.robot.command(T_base_tool)

    def set_mode(self, mode: RobotMode, stiffness: NDArray | None = None) -> None:
        self.robot.set_mode(mode, stiffness)

    def hold(self) -> RobotState:
        return self.robot.hold()
