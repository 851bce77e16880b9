"""The quaternion DMP of Ude, Nemec, Petric and Morimoto (ICRA 2014).

``τ η̇ = α_z (β_z 2 log(g ∗ q̄) − η) + f(s)``, ``τ q̇ = ½ η ∗ q``, with η = τ ω and ω the
angular velocity in the base frame. The log is sign-aware (the shortest rotation to the
goal), the demonstration is made continuous in sign before the fit, and the rollout
integrates on the unit quaternions with the exponential map, so q stays unit.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.dmp.canonical import rollout_times
from hrca.dmp.demonstration import demo_timing, lowpass
from hrca.dmp.forcing import ForcingTerm
from hrca.dmp.integrators import MAX_SUBSTEP, integrate_quaternion
from hrca.dmp.settings import DMPSettings, settings_from_options
from hrca.errors import InvalidInputError
from hrca.geometry import (
    quat_conjugate,
    quat_continuous,
    quat_log,
    quat_multiply,
    quat_normalize,
)
from hrca.jsonfile import load_document, read_json, write_json
from hrca.validation import broadcast_batches, finite_array, positive_float, vector_batch

FORMAT = "hrca.dmp.quaternion"
VERSION = 1


@dataclass(frozen=True, eq=False)
class OrientationTrajectory:
    """A rollout: times (N,) [s]; quaternions (N, 4) (w, x, y, z) and angular velocities
    (N, 3) [rad/s] in the base frame or, batched, (B, N, 4) and (B, N, 3)."""

    times: NDArray
    quaternions: NDArray
    angular_velocities: NDArray


def angular_velocities(times: NDArray, quaternions: NDArray) -> NDArray:
    """Base-frame angular velocity (T, 3) [rad/s] of a continuous sequence of unit quaternions.

    Central differences on the group, ``ω_k = 2 log(q_{k+1} ∗ q̄_{k−1}) / (t_{k+1} − t_{k−1})``,
    one-sided at the ends.
    """
    after = np.concatenate((quaternions[1:], quaternions[-1:]))
    before = np.concatenate((quaternions[:1], quaternions[:-1]))
    spans = np.concatenate((times[1:], times[-1:])) - np.concatenate((times[:1], times[:-1]))
    return 2.0 * quat_log(quat_multiply(after, quat_conjugate(before))) / spans[:, None]


class QuaternionDMP:
    """An orientation DMP learned from one demonstration.

    Parameters
    ----------
    start, goal : ndarray, shape (4,)
        The demonstration's first and last orientation (w, x, y, z).
    forcing : ForcingTerm
        The learned forcing term, weights (n_basis, 3).
    tau : float
        The demonstration's duration [s].
    dt : float
        The demonstration's mean sample step [s], the default output step.
    """

    def __init__(self, start: NDArray, goal: NDArray, forcing: ForcingTerm, tau: float, dt: float):
        self.start = start
        self.goal = goal
        self.forcing = forcing
        self.tau = tau
        self.dt = dt

    @property
    def settings(self) -> DMPSettings:
        """Gains and fit options."""
        return self.forcing.settings

    @classmethod
    def fit(cls, times: ArrayLike, quaternions: ArrayLike, n_basis: int = 50, **options: Any):
        """Learn from one demonstration: times (T,) [s], quaternions (T, 4) (w, x, y, z).

        The signs of the quaternions may flip anywhere (q and −q mixed); they need not be
        unit (they are normalised) but must not be zero. Keyword options are the fields of
        `DMPSettings`; with cutoff_hz the sign-continuous components are low-passed and
        renormalised.
        """
        settings = settings_from_options(n_basis, options)
        timing = demo_timing(times, settings.n_basis)
        values = finite_array("quaternions", quaternions)
        if values.ndim != 2 or values.shape != (timing.times.size, 4):
            raise InvalidInputError(
                f"quaternions must have shape ({timing.times.size}, 4) to match times, "
                f"got {values.shape}"
            )
        q = quat_continuous(quat_normalize(values))
        if settings.cutoff_hz is not None:
            q = quat_normalize(lowpass(q, timing.dt, settings.cutoff_hz))
        tau = timing.tau
        goal = q[-1].copy()
        omega = angular_velocities(timing.times, q)
        omega_dot = np.gradient(omega, timing.times, axis=0, edge_order=2)
        error = 2.0 * quat_log(quat_multiply(goal, quat_conjugate(q)))
        a, b = settings.alpha_z, settings.beta_z
        targets = tau**2 * omega_dot - a * (b * error - tau * omega)
        forcing = ForcingTerm.fit(timing.times, tau, targets, settings)
        return cls(q[0].copy(), goal, forcing, tau, timing.dt)

    def rollout(
        self,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        duration: float | None = None,
        dt: float | None = None,
        until: float | None = None,
    ) -> OrientationTrajectory:
        """Generate the rotation from start (4,) to goal (4,) (None: the demonstration's).

        duration, dt and until [s] as in `PositionDMP.rollout`. Starts at rest.
        """
        batch = self.rollout_batch(start, goal, duration, dt, until)
        return OrientationTrajectory(batch.times, batch.quaternions[0], batch.angular_velocities[0])

    def rollout_batch(
        self,
        starts: ArrayLike | None = None,
        goals: ArrayLike | None = None,
        duration: float | None = None,
        dt: float | None = None,
        until: float | None = None,
    ) -> OrientationTrajectory:
        """Like `rollout` for B movements at once: starts, goals (B, 4) or (4,) or None."""
        starts, goals = broadcast_batches(
            starts=quat_normalize(vector_batch("starts", starts, 4, self.start)),
            goals=quat_normalize(vector_batch("goals", goals, 4, self.goal)),
        )
        tau = self.tau if duration is None else positive_float("duration", duration)
        times = rollout_times(tau, self.dt if dt is None else dt, until)
        forcing = np.ascontiguousarray(self.forcing(times, tau))
        n_substeps = max(1, int(np.ceil(np.max(np.diff(times)) / (MAX_SUBSTEP * tau) - 1e-9)))
        quaternions = np.empty((starts.shape[0], times.size, 4))
        etas = np.empty((starts.shape[0], times.size, 3))
        a, b = self.settings.alpha_z, self.settings.beta_z
        integrate_quaternion(
            times, tau, a, b, n_substeps, starts, goals, forcing, quaternions, etas
        )
        return OrientationTrajectory(times, quaternions, etas / tau)

    def to_dict(self) -> dict[str, Any]:
        """The documented JSON form (docs/file-formats.md)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "settings": self.settings.to_dict(),
            "tau": self.tau,
            "dt": self.dt,
            "start": self.start.tolist(),
            "goal": self.goal.tolist(),
            "weights": self.forcing.weights.tolist(),
        }

    @classmethod
    def from_dict(cls, document: dict[str, Any]) -> QuaternionDMP:
        """Inverse of `to_dict`; raises InvalidInputError or KeyError on bad content."""
        settings = DMPSettings.from_dict(document["settings"])
        start = quat_normalize(finite_array("start", document["start"], (4,)))
        goal = quat_normalize(finite_array("goal", document["goal"], (4,)))
        weights = finite_array("weights", document["weights"], (settings.n_basis, 3))
        tau = positive_float("tau", document["tau"])
        return cls(
            start, goal, ForcingTerm(weights, settings), tau, positive_float("dt", document["dt"])
        )

    def save(self, path: str | os.PathLike) -> None:
        """Write the DMP as a JSON file (atomic)."""
        write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> QuaternionDMP:
        """Read a DMP written by `save`; raises FileFormatError naming what is wrong."""
        return load_document(cls.from_dict, read_json(path, FORMAT, {VERSION}), path)
