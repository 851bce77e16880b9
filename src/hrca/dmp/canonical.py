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

from hrca.errors import InvalidInputError
from hrca.validation import positive_float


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


def rollout_times(duration: float, dt: float, until: float | None) -> NDArray:
    """Output times (N,) [s] of a rollout: steps of dt from 0, the last one ending at `until`.

    `until` defaults to `duration` and must not be shorter; the last step is shortened so the
    rollout ends exactly at `until`.
    """
    duration = positive_float("duration", duration)
    dt = positive_float("dt", dt)
    end = duration if until is None else positive_float("until", until)
    if end < duration * (1.0 - 1e-12):
        raise InvalidInputError(f"until must be ≥ duration ({duration} s), got {end} s")
    if dt > duration:
        raise InvalidInputError(f"dt must not exceed the duration ({duration} s), got {dt} s")
    n_steps = int(np.ceil(end / dt - 1e-9))
    if n_steps > 10_000_000:
        raise InvalidInputError(f"until / dt asks for {n_steps} samples; at most 10 000 000")
    times = np.arange(n_steps + 1) * dt
    times[-1] = end
    return times


def rollout_clock(
    tau: float, dt: float, duration: float | None, step: float | None, until: float | None
) -> tuple[float, NDArray]:
    """(τ, times (N,)) of a rollout of a DMP demonstrated over tau [s] sampled every dt [s].

    duration, step and until are the caller's choices (None: tau, dt and the duration).
    """
    duration = tau if duration is None else positive_float("duration", duration)
    return duration, rollout_times(duration, dt if step is None else step, until)
