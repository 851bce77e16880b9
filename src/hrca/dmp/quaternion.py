"""The quaternion DMP of Ude, Nemec, Petric and Morimoto (ICRA 2014).

``τ η̇ = α_z (β_z 2 log(g ∗ q̄) − η) + f(s)``, ``τ q̇ = ½ η ∗ q``, with η = τ ω and ω the
angular velocity in the base frame. The log is sign-aware (the shortest rotation to the
goal), the demonstration is made continuous in sign before the fit, and the rollout
integrates on the unit quaternions with the exponential map, so q stays unit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.dmp.forcing import ForcingTerm, PathFit
from hrca.dmp.integrators import MAX_SUBSTEP, integrate_quaternion, rotation_errors
from hrca.dmp.primitive import Primitive
from hrca.dmp.resampling import resample_quaternions
from hrca.dmp.settings import settings_from_options
from hrca.errors import InvalidInputError
from hrca.geometry import quat_conjugate, quat_continuous, quat_multiply, quat_normalize
from hrca.validation import finite_array, unit_quaternions

#: Gauss-Newton iterations of the fit at most. They end once the largest path error is below
#: CONVERGED_RAD [rad], or shrinks by less than a factor STALLED in one iteration; the fit
#: keeps the best weights it evaluated.
MAX_ITERATIONS = 50
CONVERGED_RAD = 1e-5
STALLED = 0.9


@dataclass(frozen=True, eq=False)
class OrientationTrajectory:
    """A rollout: times (N,) [s]; quaternions (N, 4) (w, x, y, z) and angular velocities
    (N, 3) [rad/s] in the base frame or, batched, (B, N, 4) and (B, N, 3)."""

    times: NDArray
    quaternions: NDArray
    angular_velocities: NDArray


def same_sign_as(quaternions: NDArray, reference: NDArray) -> NDArray:
    """Quaternions (B, 4) with the sign that makes each closest to `reference` (4,)."""
    return np.where((quaternions @ reference)[:, None] < 0.0, -quaternions, quaternions)


class QuaternionDMP(Primitive[OrientationTrajectory]):
    """An orientation DMP learned from one demonstration (start, goal: unit quaternions
    (4,) (w, x, y, z); forcing weights (n_basis, 3)); the parameters are those of
    `Primitive`."""

    FORMAT = "hrca.dmp.quaternion"

    @classmethod
    def normalize(cls, endpoints: NDArray) -> NDArray:
        """Unit quaternions (..., 4); a zero or misshapen one is an InvalidInputError."""
        return quat_normalize(endpoints)

    @classmethod
    def stored_endpoint(cls, name: str, value: Any, size: int | None = None) -> NDArray:
        """A unit quaternion (4,) read from a file; one whose norm is off 1 is refused, not
        silently normalised (`hrca.validation.unit_quaternions`)."""
        return unit_quaternions(name, finite_array(name, value, (4,)))

    def endpoints(
        self, starts: ArrayLike | None, goals: ArrayLike | None
    ) -> tuple[NDArray, NDArray]:
        """Unit quaternions (B, 4), each start signed like the demonstrated start and each
        goal like the demonstrated goal (the attractor 2 log(g ∗ q̄) depends on the signs)."""
        starts, goals = super().endpoints(starts, goals)
        return same_sign_as(starts, self.start), same_sign_as(goals, self.goal)

    @classmethod
    def forcing_width(cls, endpoint_size: int) -> int:
        """The forcing term is a rotation vector: 3 columns."""
        return 3

    @classmethod
    def fit(cls, times: ArrayLike, quaternions: ArrayLike, n_basis: int = 50, **options: Any):
        """Learn from one demonstration: times (T,) [s], quaternions (T, 4) (w, x, y, z).

        The signs of the quaternions may flip anywhere (q and −q mixed); they need not be
        unit (they are normalised) but must not be zero. Keyword options are the fields of
        `DMPSettings`. The weights are fitted by Gauss-Newton least squares on the rotation
        from rollout to demonstration, so, as for positions, nothing is differentiated.
        """
        return cls.fit_path(PathFit(times, settings_from_options(n_basis, options)), quaternions)

    @classmethod
    def fit_path(cls, fit: PathFit, quaternions: ArrayLike) -> QuaternionDMP:
        """Learn quaternions (T, 4) sampled at the demonstration times of `fit`."""
        demo = fit.demo
        values = finite_array("quaternions", quaternions)
        if values.shape != (demo.times.size, 4):
            raise InvalidInputError(
                f"quaternions must have shape ({demo.times.size}, 4) to match times, "
                f"got {values.shape}"
            )
        q = quat_continuous(quat_normalize(values))
        start, goal = q[0].copy(), q[-1].copy()
        to_goal = quat_multiply(goal, quat_conjugate(q))
        remaining = 2.0 * np.arctan2(np.linalg.norm(to_goal[:, 1:], axis=1), to_goal[:, 0])
        if remaining.max() > np.pi + 1e-9:
            worst = int(np.argmax(remaining))
            raise InvalidInputError(
                f"the demonstration is {np.degrees(remaining[worst]):.1f}° from its goal at "
                f"t = {demo.times[worst]:.3f} s; the quaternion DMP is unstable more than half "
                "a turn from its goal: record the turn in parts of at most 180°"
            )
        path = resample_quaternions(demo.times, q, fit.times)
        weights = np.zeros((fit.settings.n_basis, 3))
        dmp = cls(start, goal, ForcingTerm(weights, fit.settings), demo.tau, demo.dt)
        # Gauss-Newton on the path: a small change δf of the forcing term turns the rollout
        # by δθ (base frame) that follows the linear transformation system, so PathFit maps
        # the rotation still left from the rollout to the demonstration onto a weight step.
        best, best_error = weights.copy(), np.inf
        for _ in range(MAX_ITERATIONS):
            rollout = dmp.integrate(
                start[None], goal[None], demo.tau, fit.times, fit.features @ weights
            )
            residual = rotation_errors(path, rollout.quaternions[0])
            error = np.abs(residual).max()
            if error >= STALLED * best_error:
                break
            best, best_error = weights.copy(), error
            if error < CONVERGED_RAD:
                break
            weights += fit.weights(residual)
        dmp.forcing.weights[:] = best
        return dmp

    def integrate(
        self, starts: NDArray, goals: NDArray, tau: float, times: NDArray, forcing: NDArray
    ) -> OrientationTrajectory:
        """Rollouts from unit quaternions starts (B, 4) to goals (B, 4) over tau [s] at times
        (N,) [s], with the forcing term f (N, 3) at those times."""
        forcing = np.ascontiguousarray(forcing)
        n_substeps = max(1, int(np.ceil(np.max(np.diff(times)) / (MAX_SUBSTEP * tau) - 1e-9)))
        quaternions = np.empty((starts.shape[0], times.size, 4))
        etas = np.empty((starts.shape[0], times.size, 3))
        a, b = self.settings.alpha_z, self.settings.beta_z
        integrate_quaternion(
            times, tau, a, b, n_substeps, starts, goals, forcing, quaternions, etas
        )
        return OrientationTrajectory(times, quaternions, etas / tau)
