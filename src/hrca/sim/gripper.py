"""The twin's gripper: it holds the bolt by turning the weld between gripper and bolt on, and
lets it go by turning it off (the fingers themselves do not move).

Released, the bolt is a free body under gravity: in a hole it seats on the bar with its
collar. Gripped again, the weld takes the bolt's pose relative to the gripper at that moment,
so the bolt does not jump into the fingers' nominal place.
"""

from __future__ import annotations

import math

import numpy as np

from hrca.devices import Gripper
from hrca.errors import DeviceError
from hrca.geometry import Pose
from hrca.sim.cell import SimCell
from hrca.sim.robot import SimRobot
from hrca.validation import positive_float

#: Columns of a weld's eq_data that hold the pose of the bolt in the gripper body's frame:
#: position (3,) [m] and quaternion (4,) (w, x, y, z).
_RELPOSE = slice(3, 10)


class SimGripper(Gripper):
    """The two-finger gripper of a `SimRobot`'s cell.

    Parameters
    ----------
    robot : SimRobot
        The arm; while the gripper opens or closes it is commanded to hold the pose it had
        when the call began, cycle by cycle (as on the real cell).
    duration : float
        How long opening or closing takes [s].
    reach : tuple of float, (2,)
        How far the bolt's tip may be from the TCP for `grip` to take it [m]: across the
        tool axis (between the fingers) and along it (the fingers' length).
    """

    def __init__(
        self, robot: SimRobot, duration: float = 0.2, reach: tuple[float, float] = (0.001, 0.01)
    ) -> None:
        self.robot = robot
        self.cell = robot.cell
        self.duration = positive_float("duration", duration)
        self.reach = (positive_float("reach[0]", reach[0]), positive_float("reach[1]", reach[1]))
        self._connected = False

    @property
    def holding(self) -> bool:
        """Whether the weld holds the bolt."""
        return self.cell.bolt_held

    def connect(self) -> None:
        """Take the gripper as it is (holding the bolt after a cell reset)."""
        self._connected = True

    def close(self) -> None:
        """Stop taking commands; the bolt stays as it is."""
        self._connected = False

    def grip(self) -> None:
        """Close (for `duration`), then hold the bolt where it is relative to the gripper.

        Raises
        ------
        DeviceError
            If not connected, or the bolt's tip is out of `reach` of the TCP (the fingers
            close on nothing).
        """
        self._require_connected()
        self._wait()
        if not self.holding:
            take_bolt(self.cell, self.reach)

    def release(self) -> None:
        """Let the bolt go, then open (for `duration`); releasing an open gripper only waits.

        Raises
        ------
        DeviceError
            If not connected.
        """
        self._require_connected()
        let_go(self.cell)
        self._wait()

    def _require_connected(self) -> None:
        if not self._connected:
            raise DeviceError("the gripper is not connected; call connect() first")

    def _wait(self) -> None:
        """Hold the arm for `duration`, one control cycle at a time."""
        pose = self.robot.hold().tool
        for _ in range(math.ceil(self.duration / self.robot.period - 1e-9)):
            self.robot.command(pose)


def take_bolt(cell: SimCell, reach: tuple[float, float] = (0.001, 0.01)) -> None:
    """Hold the bolt where it is relative to the gripper (turn the weld on).

    Raises
    ------
    DeviceError
        If the bolt's tip is farther than `reach` [m] from the TCP, across and along the tool
        axis (the fingers close on nothing).
    """
    tip = cell.tool_pose().inverse().transform(cell.bolt_pose().position)
    across, along = float(np.linalg.norm(tip[:2])), abs(float(tip[2]))
    if across > reach[0] or along > reach[1]:
        raise DeviceError(
            f"the bolt's tip is {1e3 * across:.1f} mm across and {1e3 * along:.1f} mm along "
            f"the tool axis from the TCP; the fingers reach {1e3 * reach[0]:.1f} and "
            f"{1e3 * reach[1]:.1f} mm: nothing gripped"
        )
    model, data, weld = cell.model, cell.data, cell.grip_weld
    T_world_gripper = Pose(data.xpos[cell.gripper_body], data.xquat[cell.gripper_body])
    T_world_bolt = Pose(data.xpos[cell.bolt_body], data.xquat[cell.bolt_body])
    relative = T_world_gripper.inverse() @ T_world_bolt
    model.eq_data[weld, _RELPOSE] = np.concatenate((relative.position, relative.quaternion))
    data.eq_active[weld] = 1


def let_go(cell: SimCell) -> None:
    """Let the bolt go (turn the weld off)."""
    cell.data.eq_active[cell.grip_weld] = 0
