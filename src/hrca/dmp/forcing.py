"""The learned forcing term f(s) = Φ(s) w of a DMP, and its least-squares fit on the path.

The fit is ridge least squares on the *movement itself*, not on a forcing target computed by
differentiating the demonstration twice. The transformation system is linear in the weights:
started at rest on y0, its rollout is ``y(t) = g + (y0 − g) h(t) + R(t) w``, with h the
response to the initial offset and R (N, n_basis) the response to each basis function, so
the weights that reproduce a demonstration y_d best are

    w = (RᵀR + λ I)⁻¹ Rᵀ (y_d − g − (y0 − g) h),   λ = regularization · mean(diag RᵀR).

Nothing is differentiated, so sensor noise is averaged out rather than amplified, and the
reproduction error is the smallest the basis allows for this integrator. The samples run for
``REST_WIDTHS`` Gaussian widths past τ at rest on the goal, so no weight pushes the goal away
once the movement is over.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_factor, cho_solve

from hrca.dmp.canonical import RadialBasis, phase
from hrca.dmp.integrators import linear_rollout
from hrca.dmp.settings import DMPSettings
from hrca.dmp.timing import demo_timing, rollout_times

#: How far past τ, in Gaussian widths, the fit asks the movement to rest on the goal.
REST_WIDTHS = 6.0


class ForcingTerm:
    """Weights (n_basis, n) on the radial basis of the phase.

    The weights are kept C-contiguous float64 however they were made (a solver's Fortran-order
    result or a list read from a file), so a fitted term and the same term loaded from its
    file multiply through the same BLAS kernel and give the same floats.
    """

    def __init__(self, weights: NDArray, settings: DMPSettings) -> None:
        self.weights = np.ascontiguousarray(weights, dtype=np.float64)
        self.settings = settings
        self.basis = RadialBasis(settings.n_basis, settings.alpha_s, settings.width)

    def features(self, times: NDArray, tau: float) -> NDArray:
        """Basis Φ (N, n_basis) at times (N,) [s] of a movement lasting tau [s]."""
        return self.basis.features(phase(times, tau, self.settings.alpha_s))

    def __call__(self, times: NDArray, tau: float) -> NDArray:
        """f (N, n) at times (N,) [s] of a movement lasting tau [s]."""
        return self.features(times, tau) @ self.weights


class PathFit:
    """Ridge least squares from a wanted path of the transformation system to its weights.

    Parameters
    ----------
    times : array-like, shape (T,)
        Time stamps of the demonstration [s] (checked, and shifted to start at 0).
    settings : DMPSettings
        Gains, basis and regularisation.

    Attributes
    ----------
    demo : DemoTiming
        The demonstration's time base: times from 0, duration τ, mean step dt.
    times : ndarray, shape (N,)
        Samples of the fit [s]: steps of dt over [0, τ], then the rest after τ.
    features : ndarray, shape (N, n_basis)
        The basis at those samples: f = features @ weights.
    homogeneous : ndarray, shape (N,)
        h(t): the unforced response to a unit offset between start and goal.
    """

    def __init__(self, times: ArrayLike, settings: DMPSettings) -> None:
        self.settings = settings
        self.demo = demo_timing(times, settings.n_basis)
        tau = self.demo.tau
        basis = RadialBasis(settings.n_basis, settings.alpha_s, settings.width)
        self.times = rollout_times(tau, self.demo.dt, tau * (1.0 + REST_WIDTHS * basis.time_width))
        self.features = basis.features(phase(self.times, tau, settings.alpha_s))
        # One batched rollout: column 0 is the unit offset, columns 1.. the basis functions.
        offset = np.zeros((1, settings.n_basis + 1))
        offset[0, 0] = 1.0
        forcing = np.hstack((np.zeros((self.times.size, 1)), self.features))
        errors, _ = linear_rollout(
            self.times,
            tau,
            settings.alpha_z,
            settings.beta_z,
            offset,
            np.zeros_like(offset),
            forcing,
        )
        self.homogeneous = errors[0, :, 0]
        self._response = np.ascontiguousarray(errors[0, :, 1:])
        gram = self._response.T @ self._response
        gram[np.diag_indices_from(gram)] += (
            settings.regularization * np.trace(gram) / settings.n_basis
        )
        self._gram = cho_factor(gram)

    def weights(self, path: NDArray) -> NDArray:
        """Weights (n_basis, n) whose forced response best matches `path` (N, n)."""
        return cho_solve(self._gram, self._response.T @ path)
