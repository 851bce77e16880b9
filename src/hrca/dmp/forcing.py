"""The learned forcing term f(s) = Φ(s) w of a DMP, fitted by ridge least squares."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve

from hrca.dmp.canonical import RadialBasis, phase
from hrca.dmp.settings import DMPSettings

#: How far past τ, in Gaussian widths, the fit asks for a zero forcing term.
REST_WIDTHS = 6.0


class ForcingTerm:
    """Weights (n_basis, n) on the radial basis of the phase.

    The fit is *global* ridge regression, ``w = (ΦᵀΦ + λ I)⁻¹ Φᵀ F`` over all samples at
    once (not locally weighted regression): it is the least-squares best forcing term for the
    basis; λ = settings.regularization · mean(diag ΦᵀΦ). The samples are the demonstration's
    plus zero-forcing samples for ``REST_WIDTHS`` Gaussian widths after its end (the rest on
    the goal that every DMP movement ends in), so that no weight pushes the goal away after τ.
    """

    def __init__(self, weights: NDArray, settings: DMPSettings) -> None:
        self.weights = weights
        self.settings = settings
        self.basis = RadialBasis(settings.n_basis, settings.alpha_s, settings.width)

    @classmethod
    def fit(
        cls, times: NDArray, tau: float, targets: NDArray, settings: DMPSettings
    ) -> ForcingTerm:
        """Fit weights to forcing targets (T, n) at times (T,) [s] of a movement lasting tau [s]."""
        basis = RadialBasis(settings.n_basis, settings.alpha_s, settings.width)
        # The movement ends at rest on the goal, where the forcing term that holds it is 0:
        # add those samples for as long as the last Gaussians reach past τ.
        step = tau / (times.size - 1)
        rest = tau + step * np.arange(1, int(np.ceil(REST_WIDTHS * basis.time_width * tau / step)))
        times = np.concatenate((times, rest))
        targets = np.vstack((targets, np.zeros((rest.size, targets.shape[1]))))
        features = basis.features(phase(times, tau, settings.alpha_s))
        gram = features.T @ features
        ridge = settings.regularization * np.trace(gram) / settings.n_basis
        gram[np.diag_indices_from(gram)] += ridge
        weights = solve(gram, features.T @ targets, assume_a="pos")
        return cls(weights, settings)

    def __call__(self, times: NDArray, tau: float) -> NDArray:
        """f (N, n) at times (N,) [s] of a movement lasting tau [s]."""
        return self.basis.features(phase(times, tau, self.settings.alpha_s)) @ self.weights
