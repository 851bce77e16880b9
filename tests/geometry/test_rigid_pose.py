"""`Pose`: composition, inverse, conversions and validation, on random poses.

Tolerances: positions are O(1) m and quaternions unit, so a chain of a few poses agrees to
1e-12 (a few hundred ulp); angles recovered from nearly equal quaternions to 1e-7 rad (the
angle of a rounding error of 1e-15 in a quaternion component is √(2·1e-15) ≈ 4e-8 via
the norm of the vector part, taken with atan2)."""

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_exp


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
        assert_allclose((a @ b).as_matrix(), a.as_matrix() @ b.as_matrix(), rtol=0, atol=1e-12)
        d = (a @ b) @ c
        e = a @ (b @ c)
        assert_allclose(d.as_matrix(), e.as_matrix(), rtol=0, atol=1e-12)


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
    assert_allclose(pose.transform(points), homogeneous[:, :3], rtol=0, atol=1e-12)


def test_pose_is_immutable_and_normalised():
    pose = Pose([0, 0, 0], [2, 0, 0, 0])
    assert_allclose(pose.quaternion, [1, 0, 0, 0], rtol=0, atol=1e-16)
    with pytest.raises(ValueError, match="read-only"):
        pose.position[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        pose.quaternion[0] = 1.0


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


def test_pose_json_form_round_trips():
    pose = Pose([0.1, -0.2, 0.3], quat_exp([0.1, 0.2, -0.3]))
    document = pose.to_dict()
    assert set(document) == {"position", "quaternion_wxyz"}
    assert Pose.from_dict(json.loads(json.dumps(document))).distance(pose)[0] == 0.0
