"""Inverse kinematics of the arm: damped least squares on `mj_jacSite` with a
quaternion-log orientation error (a cross-product error converges to wrong poses)."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from hrca.errors import UnreachablePoseError
from hrca.geometry import Pose


class InverseKinematics:
    """Joint positions that put a site at a pose, within joint limits.

    Parameters
    ----------
    model : mujoco.MjModel
        The model; IK runs on its own MjData, never touching the simulation's.
    site : str
        The site to place (the TCP).
    joints : sequence of str
        The arm's joints, whose qpos are solved for (the first six of qpos here).
    limits : numpy.ndarray, (6, 2)
        Joint limits, lower and upper [rad].
    damping : float
        Damping λ of the least-squares step [m or rad].
    tolerance : float
        Convergence on position [m] and rotation [rad].
    max_iterations : int
        Most least-squares steps before `solve` gives up.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str,
        joints: tuple[str, ...],
        limits: NDArray,
        damping: float = 1e-3,
        tolerance: float = 1e-6,
        max_iterations: int = 60,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site = model.site(site).id
        self.qpos = np.array([model.jnt_qposadr[model.joint(j).id] for j in joints])
        self.dofs = np.array([model.jnt_dofadr[model.joint(j).id] for j in joints])
        self.limits = limits
        self.damping = damping
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self._jacobian = np.zeros((6, model.nv))
        self._last: tuple[tuple, NDArray] | None = None  # (what was solved, its solution)

    def forward(self, joints: NDArray) -> Pose:
        """The site's pose (base frame) at joint positions (6,) [rad]."""
        self.data.qpos[self.qpos] = joints
        mujoco.mj_kinematics(self.model, self.data)
        position, quaternion = self._site()
        return Pose.trusted(position, quaternion)

    def _site(self) -> tuple[NDArray, NDArray]:
        quaternion = np.empty(4)
        mujoco.mju_mat2Quat(quaternion, self.data.site_xmat[self.site])
        return self.data.site_xpos[self.site].copy(), quaternion

    def solve(self, target: Pose, start: NDArray) -> NDArray:
        """Joint positions (6,) [rad] that reach `target` from `start`.

        Parameters
        ----------
        target : Pose
            The site's pose to reach, base frame.
        start : numpy.ndarray, (6,)
            Joint positions to start from [rad]; the solution is the nearest by continuity.

        Raises
        ------
        UnreachablePoseError
            If no solution within the joint limits is found (the pose is outside the
            workspace or needs a joint past its limit).
        """
        start = np.asarray(start, dtype=float)
        # A robot holding a pose asks for the same solution from it every cycle: the last
        # call's answer, when it asked the same (the solve is a function of these alone).
        key = (
            target.position.tobytes(),
            target.quaternion.tobytes(),
            start.tobytes(),
            self.limits.tobytes(),
            (self.damping, self.tolerance, self.max_iterations),
        )
        if self._last is not None and self._last[0] == key:
            return self._last[1].copy()
        q = self._solve(target, start)
        self._last = (key, q.copy())
        return q

    def _solve(self, target: Pose, start: NDArray) -> NDArray:
        lower, upper = self.limits.T
        q = np.minimum(np.maximum(start, lower), upper)
        goal_position, goal_quaternion = target.position, target.quaternion
        model, data, jacobian = self.model, self.data, self._jacobian
        error, turn, quaternion = np.zeros(6), np.empty(4), np.empty(4)
        gram, step = np.empty((6, 6)), np.empty(6)
        for _ in range(self.max_iterations):
            data.qpos[self.qpos] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mju_mat2Quat(quaternion, data.site_xmat[self.site])
            error[:3] = goal_position - data.site_xpos[self.site]
            mujoco.mju_negQuat(turn, quaternion)
            mujoco.mju_mulQuat(turn, goal_quaternion, turn)
            if turn[0] < 0.0:
                turn *= -1.0
            mujoco.mju_quat2Vel(error[3:], turn, 1.0)
            if np.abs(error).max() < self.tolerance:
                return q
            mujoco.mj_comPos(model, data)
            mujoco.mj_jacSite(model, data, jacobian[:3], jacobian[3:], self.site)
            arm = jacobian[:, self.dofs]
            np.matmul(arm, arm.T, out=gram)
            gram.flat[::7] += self.damping**2
            mujoco.mju_cholFactor(gram, 0.0)
            mujoco.mju_cholSolve(step, gram, error)
            q = np.minimum(np.maximum(q + arm.T @ step, lower), upper)
        at_limit = [f"j{i + 1}" for i in range(6) if q[i] in (lower[i], upper[i])]
        where = f"; joints at their limits: {', '.join(at_limit)}" if at_limit else ""
        raise UnreachablePoseError(
            f"no joint solution reaches {target} within the joint limits "
            f"({1e3 * np.linalg.norm(error[:3]):.1f} mm, "
            f"{np.degrees(np.linalg.norm(error[3:])):.2f}° short{where})"
        )
