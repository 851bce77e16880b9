"""Properties of the quaternion functions and of Pose, checked on random inputs."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from hrca.errors import InvalidInputError
from hrca.geometry import (
    Pose,
    quat_angle,
    quat_canonical,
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


def same_rotation(a, b, atol=1e-12):
    """Sign-aware equality of unit quaternions (..., 4)."""
    return np.all(np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1)) < atol)


def test_exp_of_log_is_identity_up_to_sign(rng):
    q = random_quaternions(rng)
    assert same_rotation(quat_exp(quat_log(q)), q)


def test_log_of_exp_is_identity_within_the_principal_ball(rng):
    v = rng.normal(size=(N, 3))
    v *= (rng.uniform(0, np.pi / 2 - 1e-6, N) / np.linalg.norm(v, axis=1))[:, None]
    assert np.allclose(quat_log(quat_exp(v)), v, atol=1e-12)


def test_log_is_sign_aware_and_shortest(rng):
    q = random_quaternions(rng)
    assert np.allclose(quat_log(q), quat_log(-q), atol=1e-15)
    assert np.all(np.linalg.norm(quat_log(q), axis=1) <= np.pi / 2 + 1e-15)


def test_log_and_exp_are_accurate_near_identity():
    v = np.array([[1e-15, 0, 0], [0, 1e-9, 0], [3e-8, -2e-8, 1e-8]])
    assert np.allclose(quat_log(quat_exp(v)), v, rtol=1e-12, atol=0)
    assert np.allclose(quat_exp(np.zeros(3)), [1, 0, 0, 0])


def test_multiply_is_associative_and_conjugate_inverts(rng):
    a, b, c = (random_quaternions(rng) for _ in range(3))
    left = quat_multiply(quat_multiply(a, b), c)
    right = quat_multiply(a, quat_multiply(b, c))
    assert np.allclose(left, right, atol=1e-14)
    assert np.allclose(quat_multiply(a, quat_conjugate(a)), [1, 0, 0, 0], atol=1e-14)


def test_multiply_matches_rotation_composition(rng):
    a, b = random_quaternions(rng), random_quaternions(rng)
    composed = quat_to_matrix(quat_multiply(a, b))
    assert np.allclose(composed, quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-13)


def test_matrix_conversion_matches_scipy_and_round_trips(rng):
    q = random_quaternions(rng)
    scipy_matrix = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    assert np.allclose(quat_to_matrix(q), scipy_matrix, atol=1e-14)
    back = quat_from_matrix(quat_to_matrix(q))
    assert same_rotation(back, q)
    assert np.all(back[:, 0] >= 0)


def test_rotate_matches_matrix(rng):
    q = random_quaternions(rng)
    v = rng.normal(size=(N, 3))
    assert np.allclose(quat_rotate(q, v), np.einsum("nij,nj->ni", quat_to_matrix(q), v))


def test_angle_is_sign_aware_symmetric_and_exact(rng):
    q = random_quaternions(rng)
    angles = rng.uniform(0, np.pi, N)
    axes = rng.normal(size=(N, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    turned = quat_multiply(quat_exp(0.5 * angles[:, None] * axes), q)
    assert np.allclose(quat_angle(turned, q), angles, atol=1e-9)
    assert np.allclose(quat_angle(q, turned), angles, atol=1e-9)
    assert np.allclose(quat_angle(q, -q), 0.0, atol=1e-15)
    tiny = quat_multiply(quat_exp([5e-11, 0.0, 0.0]), q[0])
    assert np.isclose(quat_angle(tiny, q[0]), 1e-10, rtol=1e-5)


def test_slerp_ends_midpoint_and_shortest_path(rng):
    a, b = random_quaternions(rng), random_quaternions(rng)
    assert same_rotation(quat_slerp(a, b, np.zeros(N)), a)
    assert same_rotation(quat_slerp(a, b, np.ones(N)), b, atol=1e-12)
    middle = quat_slerp(a, b, np.full(N, 0.5))
    assert np.allclose(quat_angle(a, middle), quat_angle(a, b) / 2, atol=1e-12)
    assert np.allclose(quat_slerp(a, -b, np.full(N, 0.5)), middle, atol=1e-12)


def test_continuous_removes_sign_flips(rng):
    q = quat_exp(np.linspace(0, 1.5, 400)[:, None] * np.array([[0.3, -0.5, 0.8]]))
    flipped = q * rng.choice([-1.0, 1.0], size=(400, 1))
    flipped[0] = q[0]
    assert np.allclose(quat_continuous(flipped), q)


def test_canonical_has_non_negative_w(rng):
    q = random_quaternions(rng)
    assert np.all(quat_canonical(q)[:, 0] >= 0)
    assert same_rotation(quat_canonical(q), q)


def test_normalize_rejects_zero_and_nan():
    with pytest.raises(InvalidInputError, match="zero norm at index"):
        quat_normalize([[1, 0, 0, 0], [0, 0, 0, 0]])
    with pytest.raises(InvalidInputError, match="NaN or Inf"):
        quat_normalize([np.nan, 0, 0, 1])
    with pytest.raises(InvalidInputError, match=r"\(\.\.\., 4\)"):
        quat_normalize([1, 0, 0])


def random_pose(rng):
    return Pose(rng.normal(size=3), rng.normal(size=4))


def test_pose_compose_with_inverse_is_identity(rng):
    for _ in range(100):
        pose = random_pose(rng)
        for product in (pose @ pose.inverse(), pose.inverse() @ pose):
            distance, angle = product.distance(Pose.identity())
            assert distance < 1e-12
            assert angle < 1e-7


def test_pose_compose_matches_matrices_and_is_associative(rng):
    for _ in range(100):
        a, b, c = (random_pose(rng) for _ in range(3))
        assert np.allclose((a @ b).as_matrix(), a.as_matrix() @ b.as_matrix(), atol=1e-12)
        d = (a @ b) @ c
        e = a @ (b @ c)
        assert np.allclose(d.as_matrix(), e.as_matrix(), atol=1e-12)


def test_pose_matrix_and_array_round_trip(rng):
    pose = random_pose(rng)
    for back in (Pose.from_matrix(pose.as_matrix()), Pose.from_array(pose.as_array())):
        distance, angle = back.distance(pose)
        assert distance < 1e-14
        assert angle < 1e-7


def test_pose_transform_points(rng):
    pose = random_pose(rng)
    points = rng.normal(size=(10, 3))
    homogeneous = np.c_[points, np.ones(10)] @ pose.as_matrix().T
    assert np.allclose(pose.transform(points), homogeneous[:, :3])


def test_pose_is_immutable_and_normalised():
    pose = Pose([0, 0, 0], [2, 0, 0, 0])
    assert np.allclose(pose.quaternion, [1, 0, 0, 0])
    with pytest.raises(ValueError, match="read-only"):
        pose.position[0] = 1.0


@pytest.mark.parametrize(
    ("matrix", "message"),
    [
        (np.diag([1.0, 1.0, 1.0, 2.0]), "bottom row"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "determinant"),
        (np.diag([2.0, 1.0, 1.0, 1.0]), "orthonormal"),
        (np.eye(3), r"shape \(4, 4\)"),
    ],
)
def test_pose_from_bad_matrix_says_why(matrix, message):
    with pytest.raises(InvalidInputError, match=message):
        Pose.from_matrix(matrix)


def test_pose_rejects_bad_shapes_and_values():
    with pytest.raises(InvalidInputError, match=r"Pose.position must have shape \(3,\)"):
        Pose([0, 0], [1, 0, 0, 0])
    with pytest.raises(InvalidInputError, match="zero norm"):
        Pose([0, 0, 0], [0, 0, 0, 0])
    with pytest.raises(InvalidInputError, match="NaN"):
        Pose([0, np.inf, 0], [1, 0, 0, 0])


unit_vectors = arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(
    lambda q: np.linalg.norm(q) > 1e-3
)


@settings(max_examples=200, deadline=None)
@given(unit_vectors, unit_vectors)
def test_angle_is_a_metric_on_rotations(a, b):
    a, b = quat_normalize(a), quat_normalize(b)
    angle = quat_angle(a, b)
    assert 0.0 <= angle <= np.pi + 1e-12
    assert np.isclose(angle, quat_angle(b, a), atol=1e-12)
    relative = quat_multiply(b, quat_conjugate(a))
    assert np.isclose(2.0 * np.linalg.norm(quat_log(relative)), angle, atol=1e-9)


def test_pose_json_form_round_trips():
    pose = Pose([0.1, -0.2, 0.3], quat_exp([0.1, 0.2, -0.3]))
    document = pose.to_dict()
    assert set(document) == {"position", "quaternion_wxyz"}
    assert Pose.from_dict(json.loads(json.dumps(document))).distance(pose)[0] == 0.0
