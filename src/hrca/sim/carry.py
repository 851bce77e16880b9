"""The worker carrying the stationary gripper with its bar about the table (the paper's
hand-over), and where the holes are while it is carried."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np

from hrca.geometry import Pose
from hrca.sim.cell import SimCell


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


def hole_poses_now(cell: SimCell) -> list[Pose]:
    """Ground truth T_base_hole of every hole where the bar is now."""
    bar = cell.model.body("bar").id
    quaternion = np.empty(4)
    mujoco.mju_mat2Quat(quaternion, cell.data.xmat[bar])
    return replace(cell.scene, T_base_bar=Pose(cell.data.xpos[bar].copy(), quaternion)).hole_poses()
