"""The scalar numba kernels against the numpy functions, and what only the kernels do: the log
that is not sign-aware, `normalize`, `cross`, and the small-angle branches of exp and log."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from numba import njit
from numpy.testing import assert_allclose
from rotation_strategies import half_rotation_vectors, unit_quaternions, vectors

from hrca.geometry import (
    _kernels,
    cross,
    quat_canonical,
    quat_conjugate,
    quat_exp,
    quat_log,
    quat_multiply,
    quat_rotate,
)
from hrca.geometry._kernels import EXP_SERIES_BELOW, LOG_LIMIT_BELOW

# The two implementations do the same operations in the same order except in exp (numpy's
# sinc) and the rotations: they agree to an ulp of their largest value, 1 for unit
# quaternions, 10 for the vectors drawn.
UNIT = 1e-15
VECTOR = 1e-14


def floats(array):
    """A tuple of Python floats, as the kernels take from Python."""
    return tuple(np.asarray(array, float).tolist())


@settings(deadline=None)
@given(unit_quaternions(), unit_quaternions(), vectors)
def test_kernels_agree_with_the_numpy_functions(a, b, v):
    def check(kernel_result, numpy_result, atol):
        assert_allclose(np.array(kernel_result), numpy_result, rtol=0, atol=atol)

    check(_kernels.multiply(floats(a), floats(b)), quat_multiply(a, b), UNIT)
    check(_kernels.conjugate(floats(a)), quat_conjugate(a), 0.0)
    check(_kernels.canonical(floats(a)), quat_canonical(a), 0.0)
    check(_kernels.rotate(floats(a), floats(v)), quat_rotate(a, v), VECTOR)
    check(_kernels.rotate_inverse(floats(a), floats(v)), quat_rotate(quat_conjugate(a), v), VECTOR)
    check(_kernels.log(_kernels.canonical(floats(a))), quat_log(a), UNIT)
    check(_kernels.cross(floats(v), floats(a[1:])), cross(v, a[1:]), VECTOR)


@settings(deadline=None)
@given(half_rotation_vectors(np.pi))
def test_exp_agrees_with_quat_exp(v):
    assert_allclose(np.array(_kernels.exp(floats(v))), quat_exp(v), rtol=0, atol=UNIT)


@settings(deadline=None)
@given(half_rotation_vectors(np.pi - 1e-9))
def test_log_as_given_inverts_exp_up_to_a_full_turn(v):
    """Not sign-aware: log takes the half-angle in [0, π] the quaternion has, so it inverts
    exp on the ball ‖v‖ < π (rotations up to 2π, which the quaternion DMP needs)."""
    assert_allclose(np.array(_kernels.log(_kernels.exp(floats(v)))), v, rtol=0, atol=1e-13)


def test_log_of_a_full_turn_is_zero():
    assert _kernels.log((-1.0, 0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)
    assert _kernels.log(_kernels.canonical((-1.0, 0.0, 0.0, 0.0))) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "size",
    [1e-150, 1e-15, 1e-10, EXP_SERIES_BELOW * (1 - 1e-9), EXP_SERIES_BELOW, 1e-6, 1e-3],
)
def test_exp_series_branch_matches_the_closed_form(size):
    """On both sides of EXP_SERIES_BELOW the kernel equals cos a, sin(a)/a · v computed
    directly (defined for a > 0), to an ulp."""
    v = size * np.array([0.6, -0.8, 0.0])
    a = math.sqrt(float(v @ v))
    expected = np.concatenate(([math.cos(a)], math.sin(a) / a * v))
    assert_allclose(np.array(_kernels.exp(floats(v))), expected, rtol=2.3e-16, atol=0)


@pytest.mark.parametrize(
    "size",
    [1e-150, 1e-15, LOG_LIMIT_BELOW * (1 - 1e-9), LOG_LIMIT_BELOW, 1e-9, 1e-6, 1e-3],
)
def test_log_limit_branch_matches_the_closed_form(size):
    """On both sides of LOG_LIMIT_BELOW the kernel equals atan2(‖u‖, w) / ‖u‖ · u computed
    directly (defined for u ≠ 0), to an ulp."""
    u = size * np.array([0.0, 0.6, -0.8])
    w = math.sqrt(1.0 - float(u @ u))
    norm = math.sqrt(float(u @ u))
    expected = math.atan2(norm, w) / norm * u
    assert_allclose(np.array(_kernels.log((w, *u))), expected, rtol=2.3e-16, atol=0)


@settings(deadline=None)
@given(unit_quaternions(), half_rotation_vectors(1.0))
def test_normalize_makes_unit_and_keeps_direction(q, scale):
    factor = 0.5 + float(np.linalg.norm(scale))  # in [0.5, 1.5]
    unit = np.array(_kernels.normalize(floats(factor * q)))
    assert np.linalg.norm(unit) == pytest.approx(1.0, rel=0, abs=UNIT)
    assert_allclose(unit, q, rtol=0, atol=UNIT)


@njit
def _read_back(quaternion, vector):
    q = _kernels.quat_of(quaternion)
    v = _kernels.vector_of(vector)
    out = np.empty(7)
    out[0], out[1], out[2], out[3] = q
    out[4], out[5], out[6] = v
    return out


def test_arrays_read_into_tuples_in_order():
    out = _read_back(np.array([1.0, 2.0, 3.0, 4.0]), np.array([5.0, 6.0, 7.0]))
    np.testing.assert_array_equal(out, np.arange(1.0, 8.0))
