"""The native teach mode in the twin: servos off, the arm moved only by the person's push
against the drive train's friction and inertia (`hrca.sim.drive_train`).

Gravity stays compensated (the model's bodies have gravcomp), as a real teach mode's
controller holds the arm's weight. MuJoCo's dry friction (dof_frictionloss) is a soft
constraint; its impedance is tightened here so the arm creeps by well under a millimetre a
second under a push below the breakaway force.
"""

from __future__ import annotations

import numpy as np

from hrca.sim.arm import JOINT_NAMES
from hrca.sim.cell import SimCell
from hrca.sim.drive_train import DRIVE_TRAIN, DriveTrain

#: MuJoCo's friction-loss constraint in this mode: time constant [s] and damping ratio, and
#: impedance (d0, d_width, width, midpoint, power); creep under 30 N ≈ 0.02 mm/s.
FRICTION_SOLREF = (0.002, 1.0)
FRICTION_SOLIMP = (0.999, 0.9999, 0.001, 0.5, 2.0)

_N = len(JOINT_NAMES)


class BackdriveMode:
    """Switch a `SimCell` into and out of the robot's native teach mode.

    Parameters
    ----------
    cell : SimCell
        The cell whose arm is back-driven.
    model : DriveTrain, optional
        Friction and reflected inertia per joint (default `DRIVE_TRAIN`).

    Notes
    -----
    `enter()` turns every actuator off (joint servos and the Cartesian spring) and gives the
    arm's 6 dofs the model's Coulomb friction, viscous friction and armature; `exit()` puts
    back what was there and makes the actuators hold where the arm is now. A `SimRobot` on the
    same cell should `hold()` after `exit()` so that its next command starts from there.
    Usable as a context manager.
    """

    def __init__(self, cell: SimCell, model: DriveTrain | None = None) -> None:
        self.cell = cell
        self.model = model or DRIVE_TRAIN
        self._saved: dict[str, np.ndarray] | None = None

    @property
    def active(self) -> bool:
        """Whether the arm is in the teach mode now."""
        return self._saved is not None

    def enter(self) -> None:
        """Servos off, drive-train friction on (does nothing if already active)."""
        if self.active:
            return
        m = self.cell.model
        self._saved = {
            "actuator_gainprm": m.actuator_gainprm.copy(),
            "actuator_biasprm": m.actuator_biasprm.copy(),
            "dof_frictionloss": m.dof_frictionloss[:_N].copy(),
            "dof_damping": m.dof_damping[:_N].copy(),
            "dof_armature": m.dof_armature[:_N].copy(),
            "dof_solref": m.dof_solref[:_N].copy(),
            "dof_solimp": m.dof_solimp[:_N].copy(),
        }
        m.actuator_gainprm[:, 0] = 0.0
        m.actuator_biasprm[:, :3] = 0.0
        m.dof_frictionloss[:_N] = self.model.coulomb
        m.dof_damping[:_N] = self.model.viscous
        m.dof_armature[:_N] = self.model.armature
        m.dof_solref[:_N] = FRICTION_SOLREF
        m.dof_solimp[:_N] = FRICTION_SOLIMP

    def exit(self) -> None:
        """Restore the drive train and the actuators, holding the current pose.

        Does nothing if not active.
        """
        if self._saved is None:
            return
        m, d = self.cell.model, self.cell.data
        m.actuator_gainprm[:] = self._saved["actuator_gainprm"]
        m.actuator_biasprm[:] = self._saved["actuator_biasprm"]
        m.dof_frictionloss[:_N] = self._saved["dof_frictionloss"]
        m.dof_damping[:_N] = self._saved["dof_damping"]
        m.dof_armature[:_N] = self._saved["dof_armature"]
        m.dof_solref[:_N] = self._saved["dof_solref"]
        m.dof_solimp[:_N] = self._saved["dof_solimp"]
        self._saved = None
        d.ctrl[:_N] = d.qpos[:_N]
        # The Cartesian spring (if it was on) anchors where the tool is, at rest.
        pose = self.cell.tool_pose()
        d.mocap_pos[0] = pose.position
        d.mocap_quat[0] = pose.quaternion
        d.ctrl[_N : 2 * _N] = 0.0

    def __enter__(self) -> BackdriveMode:
        self.enter()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.exit()
