"""The position DMP: one transformation system per dimension, any number of dimensions.

``τ ż = α_z (β_z (g − y) − z) + f(s)``, ``τ ẏ = z``. The forcing term is kept in the
demonstration's absolute units (no ``(g − y0)`` scaling): a new goal or start moves the
demonstrated shape, it never stretches it, so a coordinate that did not move in the
demonstration cannot blow up when it moves at run time.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.dmp.canonical import rollout_times
from hrca.dmp.demonstration import demo_timing, derivatives, lowpass
from hrca.dmp.forcing import ForcingTerm
from hrca.dmp.integrators import integrate_linear, linear_step
from hrca.dmp.settings import DMPSettings, settings_from_options
from hrca.errors import InvalidInputError
from hrca.jsonfile import load_document, read_json, write_json
from hrca.validation import broadcast_batches, finite_array, positive_float, vector_batch

FORMAT = "hrca.dmp.position"
VERSION = 1


@dataclass(frozen=True, eq=False)
class PositionTrajectory:
    """A rollout: times (N,) [s]; positions, velocities (N, n) or, batched, (B, N, n)."""

    times: NDArray
    positions: NDArray
    velocities: NDArray


class PositionDMP:
    """A DMP in n dimensions learned from one demonstration.

    Parameters
    ----------
    start, goal : ndarray, shape (n,)
        The demonstration's first and last sample.
    forcing : ForcingTerm
        The learned forcing term, weights (n_basis, n).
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

    @property
    def n_dims(self) -> int:
        """Dimension n of the movement."""
        return self.start.shape[0]

    @classmethod
    def fit(cls, times: ArrayLike, positions: ArrayLike, n_basis: int = 50, **options: Any):
        """Learn from one demonstration: times (T,) [s], positions (T, n).

        Keyword options are the fields of `DMPSettings` (gains, width, regularization,
        cutoff_hz).

        Raises
        ------
        InvalidInputError
            For shapes that do not match, NaN or Inf, times not increasing, or fewer samples
            than basis functions.
        """
        settings = settings_from_options(n_basis, options)
        timing = demo_timing(times, settings.n_basis)
        values = finite_array("positions", positions)
        if values.ndim == 1:
            values = values[:, None]
        if values.ndim != 2 or values.shape[0] != timing.times.size:
            raise InvalidInputError(
                f"positions must have shape ({timing.times.size}, n) to match times, "
                f"got {np.shape(positions)}"
            )
        if settings.cutoff_hz is not None:
            values = lowpass(values, timing.dt, settings.cutoff_hz)
        start, goal = values[0].copy(), values[-1].copy()
        velocity, acceleration = derivatives(values, timing.times)
        tau = timing.tau
        a, b = settings.alpha_z, settings.beta_z
        targets = tau**2 * acceleration - a * (b * (goal - values) - tau * velocity)
        forcing = ForcingTerm.fit(timing.times, tau, targets, settings)
        return cls(start, goal, forcing, tau, timing.dt)

    def rollout(
        self,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        duration: float | None = None,
        dt: float | None = None,
        until: float | None = None,
    ) -> PositionTrajectory:
        """Generate the movement from start (n,) to goal (n,) (None: the demonstration's).

        duration [s] scales the movement in time (default: the demonstration's); dt [s] is
        the output step (default: the demonstration's); until [s] ≥ duration integrates past
        the end. Returns positions and velocities (N, n), starting at rest.
        """
        batch = self.rollout_batch(start, goal, duration, dt, until)
        return PositionTrajectory(batch.times, batch.positions[0], batch.velocities[0])

    def rollout_batch(
        self,
        starts: ArrayLike | None = None,
        goals: ArrayLike | None = None,
        duration: float | None = None,
        dt: float | None = None,
        until: float | None = None,
    ) -> PositionTrajectory:
        """Like `rollout` for B movements at once: starts, goals (B, n) or (n,) or None."""
        starts, goals = broadcast_batches(
            starts=vector_batch("starts", starts, self.n_dims, self.start),
            goals=vector_batch("goals", goals, self.n_dims, self.goal),
        )
        tau = self.tau if duration is None else positive_float("duration", duration)
        times = rollout_times(tau, self.dt if dt is None else dt, until)
        steps = np.diff(times)
        a, b = self.settings.alpha_z, self.settings.beta_z
        maps = [linear_step(a, b, tau, float(h)) for h in (steps[0], steps[-1])]
        transition, gain_now, gain_next = (np.repeat(m[None], steps.size, axis=0) for m in maps[0])
        transition[-1], gain_now[-1], gain_next[-1] = maps[1]
        errors = np.empty((starts.shape[0], times.size, self.n_dims))
        velocities = np.empty_like(errors)
        forcing = np.ascontiguousarray(self.forcing(times, tau))
        integrate_linear(
            transition, gain_now, gain_next, starts - goals, forcing, errors, velocities
        )
        return PositionTrajectory(times, errors + goals[:, None, :], velocities / tau)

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
    def from_dict(cls, document: dict[str, Any]) -> PositionDMP:
        """Inverse of `to_dict`; raises InvalidInputError or KeyError on bad content."""
        settings = DMPSettings.from_dict(document["settings"])
        start = finite_array("start", document["start"], (None,))
        goal = finite_array("goal", document["goal"], (start.size,))
        weights = finite_array("weights", document["weights"], (settings.n_basis, start.size))
        tau = positive_float("tau", document["tau"])
        return cls(
            start, goal, ForcingTerm(weights, settings), tau, positive_float("dt", document["dt"])
        )

    def save(self, path: str | os.PathLike) -> None:
        """Write the DMP as a JSON file (atomic)."""
        write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> PositionDMP:
        """Read a DMP written by `save`; raises FileFormatError naming what is wrong."""
        return load_document(cls.from_dict, read_json(path, FORMAT, {VERSION}), path)
