"""The one camera model: pinhole projection and back, with Brown–Conrady distortion exactly as
OpenCV defines it."""

import cv2
import numpy as np
import pytest

from hrca.devices import CameraIntrinsics

PINHOLE = CameraIntrinsics(640, 480, 615.0, 612.0, 319.5, 241.0)
#: A RealSense D435's colour stream has distortion of this order.
DISTORTED = CameraIntrinsics(640, 480, 615.0, 612.0, 319.5, 241.0, (0.12, -0.25, 1e-3, -2e-3, 0.1))


@pytest.fixture
def points(rng):
    """Points (200, 3) [m] in the field of view, 0.3–1.2 m away."""
    z = rng.uniform(0.3, 1.2, 200)
    return np.column_stack(
        (rng.uniform(-0.45, 0.45, 200) * z, rng.uniform(-0.35, 0.35, 200) * z, z)
    )


@pytest.mark.parametrize("intrinsics", [PINHOLE, DISTORTED])
def test_projection_is_opencvs(intrinsics, points):
    expected, _ = cv2.projectPoints(
        points, np.zeros(3), np.zeros(3), intrinsics.matrix(), np.array(intrinsics.distortion)
    )
    np.testing.assert_allclose(intrinsics.project(points), expected[:, 0], rtol=0, atol=1e-9)


@pytest.mark.parametrize("intrinsics", [PINHOLE, DISTORTED])
def test_deprojection_undoes_projection(intrinsics, points):
    uv = intrinsics.project(points)
    back = intrinsics.deproject(uv[:, 0], uv[:, 1], points[:, 2])
    np.testing.assert_allclose(back, points, rtol=0, atol=1e-9)  # [m]


def test_rays_are_opencvs_undistorted_points(points):
    uv = DISTORTED.project(points)
    expected = cv2.undistortPoints(
        uv.reshape(-1, 1, 2), DISTORTED.matrix(), np.array(DISTORTED.distortion)
    ).reshape(-1, 2)
    rays = DISTORTED.rays(uv[:, 0], uv[:, 1])
    np.testing.assert_allclose(rays[:, 2], 1.0, rtol=0, atol=0)
    np.testing.assert_allclose(rays[:, :2], expected, rtol=0, atol=1e-6)


def test_a_depth_image_deprojects_pixel_by_pixel():
    depth = np.full((480, 640), 0.5)
    depth[10, 20] = 0.0
    cloud = PINHOLE.deproject_image(depth)
    assert cloud.shape == (480, 640, 3)
    np.testing.assert_allclose(
        cloud[100, 400], [0.5 * (400 - 319.5) / 615.0, 0.5 * (100 - 241.0) / 612.0, 0.5], atol=1e-15
    )
    np.testing.assert_array_equal(cloud[10, 20], [0.0, 0.0, 0.0])  # no depth: the origin
    np.testing.assert_allclose(PINHOLE.project(cloud[100, 400]), [400.0, 100.0], atol=1e-9)


def test_broadcast_pixel_grids_give_a_grid_of_rays():
    rays = PINHOLE.rays(np.arange(640)[None, :], np.arange(480)[:, None])
    assert rays.shape == (480, 640, 3)
    assert not PINHOLE.distorted
    assert DISTORTED.distorted
