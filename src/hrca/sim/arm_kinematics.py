"""The arm's forward kinematics from the twin's model, for anything that draws the robot
from joint angles alone (the driver's feedback on a real cell as much as the twin's)."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from hrca.sim.arm import JOINT_NAMES
from hrca.validation import finite_array


class ArmKinematics:
    """Joint origins of the arm of `model` (a twin's cell model) for given joint angles, on
    its own `MjData`, so that it never touches a running simulation.

    Parameters
    ----------
    model : mujoco.MjModel
        A model made by `hrca.sim` (joints j1…j6, site ``tcp``).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self._joints = [model.joint(name).id for name in JOINT_NAMES]
        self._qpos = [int(model.jnt_qposadr[j]) for j in self._joints]
        self._tcp = model.site("tcp").id

    def at(self, joints: NDArray) -> mujoco.MjData:
        """Its own `MjData` posed at joint angles `joints` (6,) [rad], after the kinematics
        (bodies' `xpos`, `xquat`, joints' `xanchor`, sites' `site_xpos` in the base frame);
        valid until the next call."""
        self.data.qpos[self._qpos] = finite_array("joints", joints, (len(JOINT_NAMES),))
        mujoco.mj_kinematics(self.model, self.data)
        return self.data

    def joint_origins(self, joints: NDArray) -> NDArray:
        """The six joints' origins and the tool centre point (7, 3) [m], base frame, for
        joint angles `joints` (6,) [rad]."""
        data = self.at(joints)
        return np.vstack((data.xanchor[self._joints], data.site_xpos[self._tcp]))
