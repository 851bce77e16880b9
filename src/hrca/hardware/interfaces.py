"""Device interfaces: what control code may ask of a robot, a wrist F/T sensor, an RGB-D
camera, a foot pedal and a clock. The MuJoCo twin (`hrca.sim`) and the real drivers implement
them, so the same control code runs on both.

Frames and units: SI; poses are `Pose` objects ``T_base_tool`` (the tool centre point in the
robot base frame); wrenches are (force [N], torque [N·m]) in the sensor frame.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from types import TracebackType
from typing import Self

import numpy as np
from numpy.typing import NDArray

from hrca.geometry import Pose


class Device(ABC):
    """A connect/close lifecycle, usable as a context manager (``with device: ...``)."""

    @abstractmethod
    def connect(self) -> None:
        """Open the connection; raises DeviceError if the device cannot be reached."""

    @abstractmethod
    def close(self) -> None:
        """Release the device (idempotent); a robot is left holding still."""

    def __enter__(self) -> Self:
        self.connect()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


class Clock(ABC):
    """Time as the control code sees it: simulated seconds in the twin, monotonic wall time
    on the real cell."""

    @abstractmethod
    def now(self) -> float:
        """Current time [s]."""

    @abstractmethod
    def sleep(self, duration: float) -> None:
        """Let `duration` [s] pass (in the twin: advance the simulation)."""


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


@dataclass(frozen=True)
class Wrench:
    """A timestamped force/torque reading: time [s], force (3,) [N], torque (3,) [N·m], in
    the sensor frame; saturated flags a reading at the sensor's range."""

    time: float
    force: NDArray
    torque: NDArray
    saturated: bool = False

    def as_array(self) -> NDArray:
        """(6,) [fx, fy, fz, tx, ty, tz]."""
        return np.concatenate((self.force, self.torque))


class ForceTorqueSensor(Device):
    """A wrist force/torque sensor."""

    @property
    @abstractmethod
    def rate(self) -> float:
        """Sample rate [Hz]."""

    @property
    @abstractmethod
    def T_tool_sensor(self) -> Pose:
        """Pose of the sensor frame in the tool frame."""

    @abstractmethod
    def read(self) -> Wrench:
        """The latest sample (biased by the last `tare`)."""

    @abstractmethod
    def tare(self, n_samples: int = 50) -> Wrench:
        """Average `n_samples` readings and subtract that bias from later readings; returns
        the bias."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an image of width × height [px]: focal lengths fx, fy [px],
    principal point cx, cy [px], and distortion coefficients (k1, k2, p1, p2, k3)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def matrix(self) -> NDArray:
        """The 3×3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    """One capture: colour (H, W, 3) uint8 RGB; depth (H, W) float32 [m] along the optical
    axis, aligned to colour, 0 where invalid; intrinsics; time [s]; and T_base_camera, the
    optical frame (x right, y down, z forward) in the robot base frame, where known."""

    color: NDArray
    depth: NDArray
    intrinsics: CameraIntrinsics
    time: float
    T_base_camera: Pose | None = None
    extras: dict[str, NDArray] = field(default_factory=dict)


class RGBDCamera(Device):
    """A colour + depth camera with depth aligned to colour."""

    @property
    @abstractmethod
    def intrinsics(self) -> CameraIntrinsics:
        """Intrinsics of the colour image (and the aligned depth)."""

    @abstractmethod
    def capture(self) -> RGBDFrame:
        """Take one frame."""


@dataclass(frozen=True)
class StepEvent:
    """A press of the step signal (foot pedal) at time [s]."""

    time: float


class StepSignal(Device):
    """The foot pedal that moves the collaborative task to its next step."""

    @abstractmethod
    def poll(self) -> StepEvent | None:
        """The oldest press not yet taken, or None."""

    @abstractmethod
    def wait(self, timeout: float) -> StepEvent | None:
        """Wait up to `timeout` [s] for a press; None if none came."""


class Gripper(Device):
    """The gripper on the tool that holds the part (the bolt): closes on it and lets it go."""

    @property
    @abstractmethod
    def holding(self) -> bool:
        """Whether the gripper is closed on the part (as its last grip or release left it)."""

    @abstractmethod
    def grip(self) -> None:
        """Close on the part and wait until the gripper has closed.

        Raises
        ------
        DeviceError
            If the gripper is not connected, or closing it is not confirmed in time.
        """

    @abstractmethod
    def release(self) -> None:
        """Open and wait until the gripper has opened (also when it is open already).

        Raises
        ------
        DeviceError
            If the gripper is not connected, or opening it is not confirmed in time.
        """
