"""Phase and basis."""

import numpy as np
import pytest

from hrca.dmp.canonical import PAD, RadialBasis, phase
from hrca.errors import InvalidInputError


def test_phase_solves_the_canonical_system():
    times = np.linspace(0, 3, 301)
    s = phase(times, tau=3.0, alpha_s=4.0)
    assert s[0] == 1.0
    assert s[-1] == pytest.approx(np.exp(-4.0))
    # τ ṡ = −α_s s
    assert np.allclose(3.0 * np.gradient(s, times)[1:-1], -4.0 * s[1:-1], rtol=1e-3)


def test_basis_is_evenly_spaced_in_time_and_covers_the_movement():
    basis = RadialBasis(n_basis=20, alpha_s=4.0, width=1.0)
    spacing = np.diff(basis.fractions)
    assert np.allclose(spacing, spacing[0])
    assert basis.fractions[PAD] == pytest.approx(0.0)
    assert basis.fractions[-1 - PAD] == pytest.approx(1.0)
    middle = basis.features(phase(np.linspace(0.3, 0.7, 500), 1.0, 4.0))
    # Away from the ends of the basis the Gaussians sum to a constant (no ripple).
    total = middle.sum(axis=1)
    assert np.ptp(total) / total.mean() <= 1e-7


def test_basis_dies_out_after_the_movement():
    basis = RadialBasis(n_basis=20, alpha_s=4.0, width=1.0)
    later = basis.features(phase(np.array([2.0, 3.0, 100.0]), 1.0, 4.0))
    assert np.all(later == 0.0)


def test_settings_take_numpy_numbers_and_refuse_booleans():
    from hrca.dmp import DMPSettings

    settings = DMPSettings(n_basis=np.int64(30), regularization=np.float32(1e-7))
    assert settings.n_basis == 30
    assert isinstance(settings.n_basis, int)
    with pytest.raises(InvalidInputError, match="alpha_z must be a finite number"):
        DMPSettings(alpha_z=True)


@pytest.mark.parametrize("alpha_s", [355.0, 1e300])
def test_a_decay_beyond_the_float64_phases_is_refused(alpha_s):
    # Found by tests/test_reader_properties.py: alpha_s 355 in a skill file overflowed exp().
    from hrca.dmp import DMPSettings

    DMPSettings(n_basis=6, alpha_s=100.0)
    with pytest.raises(InvalidInputError, match=r"alpha_s must be at most 100"):
        DMPSettings(n_basis=6, alpha_s=alpha_s)
