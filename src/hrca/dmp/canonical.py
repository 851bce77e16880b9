"""The canonical system and the radial basis functions of the forcing term.

The phase follows ``τ ṡ = −α_s s`` with ``s(0) = 1``, solved exactly: ``s(t) = exp(−α_s t / τ)``.
The forcing term is ``f(s) = Σ_i ψ_i(s) w_i`` with Gaussians in the log of the phase,
``ψ_i(s) = exp(−(ln s − ln c_i)² / (2 α_s² σ²))``: in time they are evenly spaced (over the
movement and PAD spacings beyond each end), equally wide (σ, a fraction of τ) and symmetric,
so that together they represent smooth functions of time, constants included, with no
ripple. They are not normalised and not multiplied by s: a normalised mixture tends to a
weighted mean of its weights as s → 0, which pushes the goal away long after the movement,
whereas these die out a few widths after τ, so f = 0 once the movement is over and the goal
is held for good. Weights keep the units of f.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


def phase(times: NDArray, tau: float, alpha_s: float) -> NDArray:
    """Phase s (N,) in (0, 1] at times (N,) [s] of a movement of duration tau [s]."""
    return np.exp(-alpha_s * np.asarray(times, dtype=np.float64) / tau)


#: Basis centres placed beyond each end of the movement, in centre spacings.
PAD = 2


class RadialBasis:
    """Gaussian features of the phase, evenly spaced and equally wide in time.

    Parameters
    ----------
    n_basis : int
        Number of basis functions, ≥ 2 · PAD + 2.
    alpha_s : float
        Decay of the canonical system.
    width : float
        Standard deviation of each Gaussian in units of the spacing of the centres.
    """

    def __init__(self, n_basis: int, alpha_s: float, width: float) -> None:
        self.alpha_s = alpha_s
        # Centres evenly spaced in time, reaching PAD spacings before 0 and after τ, so that
        # the ends of the movement sit under whole Gaussians rather than half ones.
        spacing = 1.0 / (n_basis - 1 - 2 * PAD)
        #: Centres as fractions of τ, and the phases c_i = exp(−α_s · fraction) there.
        self.fractions = (np.arange(n_basis) - PAD) * spacing
        self.centres = np.exp(-alpha_s * self.fractions)
        #: Standard deviation of each Gaussian in time, as a fraction of τ.
        self.time_width = width * spacing

    def features(self, s: NDArray) -> NDArray:
        """Feature matrix Φ (N, n_basis) at phases s (N,): f = Φ w for weights w (n_basis, n)."""
        fractions = -np.log(np.asarray(s, dtype=np.float64)) / self.alpha_s
        first, spacing = self.fractions[0], self.fractions[1] - self.fractions[0]
        return _gaussians(fractions, first, spacing, self.fractions.size, self.time_width)


@njit(cache=True)
def _gaussians(x, first, spacing, n, width):
    """exp(−(x_k − c_i)² / 2 width²) (N, n) at x (N,) for centres c_i = first + i · spacing,
    left at 0 beyond 9 widths (< e⁻⁴⁰)."""
    out = np.zeros((x.size, n))
    reach = 9.0 * width
    scale = 1.0 / width
    for k in range(x.size):
        low = max(0, int(np.ceil((x[k] - reach - first) / spacing)))
        high = min(n, int(np.floor((x[k] + reach - first) / spacing)) + 1)
        for i in range(low, high):
            u = (x[k] - first - i * spacing) * scale
            out[k, i] = np.exp(-0.5 * u * u)
    return out
