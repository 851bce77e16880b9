"""The quaternion algebra's properties, checked once on both implementations: the vectorised
numpy functions (`hrca.geometry`) and the scalar numba kernels (`hrca.geometry._kernels`,
called one quaternion at a time, `log` made sign-aware with `canonical` as `quat_log` is).

Tolerances: one rounding of a product of unit quaternions is ~1e-16 per component, so
identities of unit quaternions hold to 1e-15 (a few ulp of 1); rotated vectors have
components up to 10, so they hold to 1e-13 (an ulp of 10 is 1.8e-15, with margin for the
~10 operations of a rotation)."""

from typing import NamedTuple

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from rotation_strategies import (
    angles,
    assert_same_rotation,
    axes,
    half_rotation_vectors,
    unit_quaternions,
    vectors,
)
from scipy.spatial.transform import Rotation

from hrca.geometry import (
    _kernels,
    quat_canonical,
    quat_conjugate,
    quat_exp,
    quat_log,
    quat_multiply,
    quat_rotate,
)

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
UNIT = 1e-15  # identities of unit quaternions (see the module docstring)
VECTOR = 1e-13  # identities of rotated vectors with components ≤ 10


class Algebra(NamedTuple):
    """One implementation: every function takes and returns numpy arrays."""

    multiply: object
    conjugate: object
    canonical: object
    rotate: object
    rotate_inverse: object
    exp: object
    log: object  # sign-aware


def _kernel(function):
    """A kernel called with arrays: tuples of Python floats in, an array out."""

    def call(*arrays):
        return np.array(function(*(tuple(np.asarray(a, float).tolist()) for a in arrays)))

    return call


NUMPY = Algebra(
    quat_multiply,
    quat_conjugate,
    quat_canonical,
    quat_rotate,
    lambda q, v: quat_rotate(quat_conjugate(q), v),
    quat_exp,
    quat_log,
)
KERNELS = Algebra(
    _kernel(_kernels.multiply),
    _kernel(_kernels.conjugate),
    _kernel(_kernels.canonical),
    _kernel(_kernels.rotate),
    _kernel(_kernels.rotate_inverse),
    _kernel(_kernels.exp),
    _kernel(lambda q: _kernels.log(_kernels.canonical(q))),
)
both = pytest.mark.parametrize("algebra", [NUMPY, KERNELS], ids=["numpy", "kernels"])


def matrix(q):
    """Rotation matrix (3, 3) of q (w, x, y, z) by scipy, the independent reference."""
    return Rotation.from_quat(np.roll(q, -1)).as_matrix()


@both
@settings(deadline=None)
@given(unit_quaternions(), unit_quaternions(), unit_quaternions())
def test_multiply_is_associative(algebra, a, b, c):
    left = algebra.multiply(algebra.multiply(a, b), c)
    right = algebra.multiply(a, algebra.multiply(b, c))
    assert_allclose(left, right, rtol=0, atol=UNIT)


@both
@settings(deadline=None)
@given(unit_quaternions())
def test_identity_and_inverse(algebra, q):
    assert_allclose(algebra.multiply(IDENTITY, q), q, rtol=0, atol=UNIT)
    assert_allclose(algebra.multiply(q, IDENTITY), q, rtol=0, atol=UNIT)
    assert_allclose(algebra.multiply(q, algebra.conjugate(q)), IDENTITY, rtol=0, atol=UNIT)
    assert_allclose(algebra.multiply(algebra.conjugate(q), q), IDENTITY, rtol=0, atol=UNIT)


@both
@settings(deadline=None)
@given(unit_quaternions(), unit_quaternions())
def test_conjugate_of_a_product_reverses_it(algebra, a, b):
    left = algebra.conjugate(algebra.multiply(a, b))
    right = algebra.multiply(algebra.conjugate(b), algebra.conjugate(a))
    assert_allclose(left, right, rtol=0, atol=UNIT)


@both
@settings(deadline=None)
@given(unit_quaternions(), unit_quaternions())
def test_multiply_matches_the_matrix_product(algebra, a, b):
    assert_allclose(matrix(algebra.multiply(a, b)), matrix(a) @ matrix(b), rtol=0, atol=1e-14)


@both
@settings(deadline=None)
@given(unit_quaternions(), vectors)
def test_rotate_matches_the_matrix_and_rotate_inverse_its_transpose(algebra, q, v):
    assert_allclose(algebra.rotate(q, v), matrix(q) @ v, rtol=0, atol=VECTOR)
    assert_allclose(algebra.rotate_inverse(q, v), matrix(q).T @ v, rtol=0, atol=VECTOR)
    assert_allclose(algebra.rotate_inverse(q, algebra.rotate(q, v)), v, rtol=0, atol=VECTOR)


@both
@settings(deadline=None)
@given(unit_quaternions(), unit_quaternions(), vectors)
def test_rotating_by_a_product_rotates_twice(algebra, a, b, v):
    once = algebra.rotate(algebra.multiply(a, b), v)
    assert_allclose(once, algebra.rotate(a, algebra.rotate(b, v)), rtol=0, atol=VECTOR)


@both
@settings(deadline=None)
@given(unit_quaternions(), vectors)
def test_q_and_minus_q_rotate_alike(algebra, q, v):
    assert_allclose(algebra.rotate(-q, v), algebra.rotate(q, v), rtol=0, atol=VECTOR)


@both
@settings(deadline=None)
@given(unit_quaternions())
def test_exp_of_log_is_the_rotation(algebra, q):
    """Also near the identity and near a half turn, where log's axis is least defined."""
    assert_same_rotation(algebra.exp(algebra.log(q)), q, atol=UNIT)


@both
@settings(deadline=None)
@given(half_rotation_vectors(np.pi / 2 - 1e-9))
def test_log_of_exp_is_the_vector_inside_the_principal_ball(algebra, v):
    """‖v‖ < π/2: the rotation is less than a half turn, so the shortest log is v itself."""
    assert_allclose(algebra.log(algebra.exp(v)), v, rtol=0, atol=UNIT)


@both
@settings(deadline=None)
@given(half_rotation_vectors(1e-7))
def test_log_of_exp_is_relatively_exact_near_the_identity(algebra, v):
    # atol: a subnormal component (below 2.2e-308) has fewer than 53 significant bits.
    assert_allclose(algebra.log(algebra.exp(v)), v, rtol=1e-15, atol=1e-300)


@both
@settings(deadline=None)
@given(axes, angles)
def test_log_recovers_angle_and_axis(algebra, axis, angle):
    """2 log q of a rotation by `angle` ∈ [0, π] about `axis` is angle · axis, to 2e-15 rad
    also within 1e-7 rad of 0 and of π (w = cos(angle / 2) ≥ 0 there, so no sign flips)."""
    q = np.concatenate(([np.cos(angle / 2)], np.sin(angle / 2) * axis))
    assert_allclose(2.0 * algebra.log(q), angle * axis, rtol=0, atol=2 * UNIT)


@both
@settings(deadline=None)
@given(unit_quaternions())
def test_log_is_sign_aware_and_shortest(algebra, q):
    log_q, log_minus_q = algebra.log(q), algebra.log(-q)
    assert np.linalg.norm(log_q) <= np.pi / 2 + UNIT
    if q[0] != 0.0:
        # canonical(−q) is canonical(q), bit for bit: the same path.
        np.testing.assert_array_equal(log_q, log_minus_q)
    else:
        # Exactly a half turn: ±(π/2) u are the same rotation.
        assert_same_rotation(algebra.exp(log_q), algebra.exp(log_minus_q), atol=UNIT)


@both
@settings(deadline=None)
@given(unit_quaternions())
def test_canonical_keeps_the_rotation_with_w_non_negative(algebra, q):
    c = algebra.canonical(q)
    assert c[0] >= 0.0
    assert_same_rotation(c, q, atol=0.0)


@both
@given(st.sampled_from([0.0, 1e-300, 1e-12, 1e-8]))
def test_exp_at_and_near_zero(algebra, size):
    v = np.array([size, 0.0, 0.0])
    assert_allclose(algebra.exp(v), [np.cos(size), size, 0.0, 0.0], rtol=1e-15, atol=0)
