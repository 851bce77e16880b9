"""The worker carrying the stationary gripper with its bar about the table (the paper's
hand-over), and where the holes are while it is carried."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np

from hrca.geometry import Pose, quat_slerp
from hrca.profiles import minimum_jerk
from hrca.sim.cell import SimCell
from hrca.validation import positive_float


def move_bar(cell: SimCell, T_base_fixture: Pose) -> None:
    """Put the stationary gripper with its bar at `T_base_fixture`.

    The camera sees it there from the next frame on (the physics is not stepped).
    """
    model = cell.model
    T_base_bar = T_base_fixture @ Pose([cell.scene.slide, 0.0, 0.0])
    for name, pose in (("fixture", T_base_fixture), ("bar", T_base_bar)):
        body = model.body(name).id
        model.body_pos[body] = pose.position
        model.body_quat[body] = pose.quaternion
    mujoco.mj_kinematics(model, cell.data)


class BarCarrier:
    """The worker carrying the bar (its stationary gripper) from where it is to `T_base_end`
    [base frame], along a minimum-jerk path from simulated time `start` [s] for `duration`
    [s], then leaving it there; moves it at every physics step once `attach`ed."""

    def __init__(self, cell: SimCell, T_base_end: Pose, start: float, duration: float) -> None:
        self.cell, self.end = cell, T_base_end
        self.start, self.duration = float(start), positive_float("duration", duration)
        self.begin = cell.scene.T_base_fixture()
        self._done = False

    def attach(self) -> None:
        """Start listening to the cell's physics steps."""
        self.cell.on_step(self._move)

    def pose(self, time: float) -> Pose:
        """Where the fixture is at `time` [s]."""
        s, _ = minimum_jerk((time - self.start) / self.duration)
        position = self.begin.position + s * (self.end.position - self.begin.position)
        quaternion = quat_slerp(self.begin.quaternion, self.end.quaternion, s)
        return Pose(position, quaternion)

    def _move(self) -> None:
        now = self.cell.time
        if self._done or now < self.start:
            return
        move_bar(self.cell, self.pose(now))
        self._done = now >= self.start + self.duration


def bar_pose_now(cell: SimCell) -> Pose:
    """Ground truth T_base_bar where the bar is now."""
    bar = cell.model.body("bar").id
    quaternion = np.empty(4)
    mujoco.mju_mat2Quat(quaternion, cell.data.xmat[bar])
    return Pose(cell.data.xpos[bar].copy(), quaternion)


def hole_poses_now(cell: SimCell) -> list[Pose]:
    """Ground truth T_base_hole of every hole where the bar is now."""
    return replace(cell.scene, T_base_bar=bar_pose_now(cell)).hole_poses()
