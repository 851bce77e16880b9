"""The vectorised quaternion functions beyond the algebra (test_quaternion_algebra.py):
broadcasting, matrices, angles, interpolation, sign continuity and input checks.

Tolerances are stated per assertion: 1e-15 for unit-quaternion identities (a few ulp of 1),
1e-12 where a quaternion passes through log, exp and products, 1e-9 rad for angles recovered
from scipy's matrices."""

import numpy as np
import pytest
from hypothesis import given, settings
from numpy.testing import assert_allclose
from rotation_strategies import assert_same_rotation, unit_quaternions
from scipy.spatial.transform import Rotation

from hrca.errors import InvalidInputError
from hrca.geometry import (
    quat_angle,
    quat_conjugate,
    quat_continuous,
    quat_exp,
    quat_from_matrix,
    quat_log,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_slerp,
    quat_to_matrix,
)

N = 500


def random_quaternions(rng, n=N):
    return quat_normalize(rng.normal(size=(n, 4)))


def test_functions_broadcast_over_leading_axes(rng):
    """A (2, N) batch against one quaternion gives, row by row, the single results."""
    a = random_quaternions(rng, 2 * N).reshape(2, N, 4)
    b = random_quaternions(rng, 1)[0]
    v = rng.normal(size=(2, N, 3))
    batch = quat_multiply(a, b), quat_rotate(a, v), quat_log(a), quat_exp(v), quat_angle(a, b)
    for i, j in ((0, 0), (1, N - 1)):
        single = (
            quat_multiply(a[i, j], b),
            quat_rotate(a[i, j], v[i, j]),
            quat_log(a[i, j]),
            quat_exp(v[i, j]),
            quat_angle(a[i, j], b),
        )
        for many, one in zip(batch, single, strict=True):
            assert_allclose(many[i, j], one, rtol=0, atol=1e-15)


def test_matrix_conversion_matches_scipy_and_round_trips(rng):
    q = random_quaternions(rng)
    scipy_matrix = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    assert_allclose(quat_to_matrix(q), scipy_matrix, rtol=0, atol=1e-14)
    back = quat_from_matrix(quat_to_matrix(q))
    assert_same_rotation(back, q, atol=1e-12)
    assert np.all(back[:, 0] >= 0)


def test_angle_is_sign_aware_symmetric_and_exact(rng):
    q = random_quaternions(rng)
    angles = rng.uniform(0, np.pi, N)
    axes = rng.normal(size=(N, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    turned = quat_multiply(quat_exp(0.5 * angles[:, None] * axes), q)
    assert_allclose(quat_angle(turned, q), angles, rtol=0, atol=1e-9)
    assert_allclose(quat_angle(q, turned), angles, rtol=0, atol=1e-9)
    assert_allclose(quat_angle(q, -q), 0.0, rtol=0, atol=1e-15)
    tiny = quat_multiply(quat_exp([5e-11, 0.0, 0.0]), q[0])
    assert quat_angle(tiny, q[0]) == pytest.approx(1e-10, rel=1e-5)


def test_slerp_ends_midpoint_and_shortest_path(rng):
    a, b = random_quaternions(rng), random_quaternions(rng)
    assert_same_rotation(quat_slerp(a, b, np.zeros(N)), a, atol=1e-12)
    assert_same_rotation(quat_slerp(a, b, np.ones(N)), b, atol=1e-12)
    middle = quat_slerp(a, b, np.full(N, 0.5))
    assert_allclose(quat_angle(a, middle), quat_angle(a, b) / 2, rtol=0, atol=1e-12)
    assert_allclose(quat_slerp(a, -b, np.full(N, 0.5)), middle, rtol=0, atol=1e-12)


def test_continuous_removes_sign_flips(rng):
    q = quat_exp(np.linspace(0, 1.5, 400)[:, None] * np.array([[0.3, -0.5, 0.8]]))
    flipped = q * rng.choice([-1.0, 1.0], size=(400, 1))
    flipped[0] = q[0]
    # Exact: the function only flips signs of stored values.
    np.testing.assert_array_equal(quat_continuous(flipped), q)


def test_normalize_rejects_zero_and_nan():
    with pytest.raises(InvalidInputError, match="zero norm at index"):
        quat_normalize([[1, 0, 0, 0], [0, 0, 0, 0]])
    with pytest.raises(InvalidInputError, match="NaN or Inf"):
        quat_normalize([np.nan, 0, 0, 1])
    with pytest.raises(InvalidInputError, match=r"\(\.\.\., 4\)"):
        quat_normalize([1, 0, 0])


@settings(max_examples=200, deadline=None)
@given(unit_quaternions(), unit_quaternions())
def test_angle_is_a_metric_on_rotations(a, b):
    angle = quat_angle(a, b)
    assert 0.0 <= angle <= np.pi + 1e-12
    assert quat_angle(b, a) == pytest.approx(angle, abs=1e-12)
    relative = quat_multiply(b, quat_conjugate(a))
    assert 2.0 * np.linalg.norm(quat_log(relative)) == pytest.approx(angle, abs=1e-9)
