"""The position DMP: one transformation system per dimension, any number of dimensions.

``τ ż = α_z (β_z (g − y) − z) + f(s)``, ``τ ẏ = z``. The forcing term is kept in the
demonstration's absolute units (no ``(g − y0)`` scaling): a new goal or start moves the
demonstrated shape, it never stretches it, so a coordinate that did not move in the
demonstration cannot blow up when it moves at run time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.dmp.forcing import ForcingTerm, PathFit
from hrca.dmp.integrators import linear_rollout
from hrca.dmp.primitive import Primitive
from hrca.dmp.resampling import resample
from hrca.dmp.settings import settings_from_options
from hrca.errors import InvalidInputError
from hrca.validation import finite_array


@dataclass(frozen=True, eq=False)
class PositionTrajectory:
    """A rollout: times (N,) [s]; positions, velocities (N, n) or, batched, (B, N, n)."""

    times: NDArray
    positions: NDArray
    velocities: NDArray


class PositionDMP(Primitive[PositionTrajectory]):
    """A DMP in n dimensions learned from one demonstration (start, goal: (n,)); the
    parameters are those of `Primitive`."""

    FORMAT = "hrca.dmp.position"

    @property
    def n_dims(self) -> int:
        """Dimension n of the movement."""
        return self.start.shape[0]

    @classmethod
    def fit(cls, times: ArrayLike, positions: ArrayLike, n_basis: int = 50, **options: Any):
        """Learn from one demonstration: times (T,) [s], positions (T, n).

        Keyword options are the fields of `DMPSettings` (gains, width, regularization). The
        fit is least squares on the positions (see `hrca.dmp.forcing`); raw, noisy
        kinesthetic data needs no filtering first.

        Raises
        ------
        InvalidInputError
            For shapes that do not match, NaN or Inf, times not increasing, or fewer samples
            than basis functions.
        """
        return cls.fit_path(PathFit(times, settings_from_options(n_basis, options)), positions)

    @classmethod
    def fit_path(cls, fit: PathFit, positions: ArrayLike) -> PositionDMP:
        """Learn positions (T, n) sampled at the demonstration times of `fit`."""
        demo = fit.demo
        values = finite_array("positions", positions)
        if values.ndim == 1:
            values = values[:, None]
        if values.ndim != 2 or values.shape[0] != demo.times.size or values.shape[1] == 0:
            raise InvalidInputError(
                f"positions must have shape ({demo.times.size}, n) to match times, "
                f"got {np.shape(positions)}"
            )
        start, goal = values[0].copy(), values[-1].copy()
        path = resample(demo.times, values, fit.times) - goal
        weights = fit.weights(path - np.outer(fit.homogeneous, start - goal))
        return cls(start, goal, ForcingTerm(weights, fit.settings), demo.tau, demo.dt)

    def integrate(
        self, starts: NDArray, goals: NDArray, tau: float, times: NDArray, forcing: NDArray
    ) -> PositionTrajectory:
        """Rollouts from starts (B, n) to goals (B, n) over tau [s] at times (N,) [s], with the
        forcing term f (N, n) at those times."""
        s = self.settings
        positions, velocities = linear_rollout(
            times, tau, s.alpha_z, s.beta_z, starts, goals, forcing
        )
        return PositionTrajectory(times, positions, velocities)
