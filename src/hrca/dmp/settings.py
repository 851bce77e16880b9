"""Gains and fitting options shared by every DMP in hrca."""

from __future__ import annotations

import numbers
from dataclasses import asdict, dataclass
from typing import Any

from hrca.errors import InvalidInputError

#: Largest decay of the canonical system: the phases of the basis centres, exp(−α_s · t/τ) from
#: two spacings before the movement to two after it, stay finite and non-zero in float64.
MAX_ALPHA_S = 100.0


@dataclass(frozen=True)
class DMPSettings:
    """Parameters of the canonical and transformation systems and of the fit.

    Attributes
    ----------
    n_basis : int
        Radial basis functions per dimension of the forcing term (≥ 6), counting the four
        whose centres lie beyond the ends of the movement (two on each side).
    alpha_z, beta_z : float
        Spring-damper gains of the transformation system
        ``τ ż = α_z (β_z (g − y) − z) + f``; ``beta_z = alpha_z / 4`` is critically damped.
    alpha_s : float
        Decay of the canonical system ``τ ṡ = −α_s s``; the phase is ``exp(−α_s)`` at ``t = τ``
        (at most `MAX_ALPHA_S`).
    width : float
        Standard deviation of each basis function in units of the spacing of the centres
        (centres are evenly spaced in time, from two spacings before the movement to two
        after it).
    regularization : float
        Ridge penalty of the weight fit, relative to the mean diagonal of RᵀR (R: the response
        of the transformation system to each basis function, see `hrca.dmp.forcing`). It
        keeps the weights of basis functions that barely move the path bounded.
    """

    n_basis: int = 50
    alpha_z: float = 25.0
    beta_z: float = 6.25
    alpha_s: float = 4.0
    width: float = 1.0
    regularization: float = 1e-7

    def __post_init__(self) -> None:
        def is_real(value: Any) -> bool:
            return isinstance(value, numbers.Real) and not isinstance(value, bool)

        n_basis = self.n_basis
        if not isinstance(n_basis, numbers.Integral) or isinstance(n_basis, bool) or n_basis < 6:
            raise InvalidInputError(f"n_basis must be an integer ≥ 6, got {n_basis!r}")
        object.__setattr__(self, "n_basis", int(n_basis))
        for name in ("alpha_z", "beta_z", "alpha_s", "width"):
            value = getattr(self, name)
            if not is_real(value) or not 0 < value < float("inf"):
                raise InvalidInputError(f"{name} must be a finite number > 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.alpha_s > MAX_ALPHA_S:
            raise InvalidInputError(
                f"alpha_s must be at most {MAX_ALPHA_S:g} (the phase at t = τ is exp(−alpha_s)), "
                f"got {self.alpha_s!r}"
            )
        if not is_real(self.regularization) or not 0 <= self.regularization < 1:
            raise InvalidInputError(
                f"regularization must be a number in [0, 1), got {self.regularization!r}"
            )
        object.__setattr__(self, "regularization", float(self.regularization))

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DMPSettings:
        """Inverse of `to_dict`; unknown keys are an error."""
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise InvalidInputError(f"unknown DMP settings {sorted(unknown)}")
        return cls(**data)


def settings_from_options(n_basis: int, options: dict[str, Any]) -> DMPSettings:
    """DMPSettings from a fit's keyword arguments, naming the valid ones if one is unknown."""
    fields = set(DMPSettings.__dataclass_fields__) - {"n_basis"}
    unknown = set(options) - fields
    if unknown:
        raise InvalidInputError(
            f"unknown DMP option(s) {sorted(unknown)}; valid options are {sorted(fields)}"
        )
    return DMPSettings(n_basis=n_basis, **options)
