"""The RGB-D camera, its frames, and the one camera model of hrca: `CameraIntrinsics`, a pinhole
with Brown–Conrady lens distortion (OpenCV's k1, k2, p1, p2, k3), that projects points of the
optical frame (x right, y down, z forward) to pixels and back.

Pixel coordinates (u, v) [px] have integer values at pixel centres: pixel (0, 0)'s centre is
(0, 0), as in OpenCV.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.devices.device import Device
from hrca.geometry import Pose

#: Fixed-point iterations that undo the distortion (as OpenCV's undistortPoints does); a few
#: suffice for a RealSense's mild distortion.
UNDISTORT_ITERATIONS = 20


@dataclass(frozen=True)
class CameraIntrinsics:
    """Intrinsics of an image of width × height [px].

    Parameters
    ----------
    width, height : int
        Image size [px].
    fx, fy : float
        Focal lengths [px].
    cx, cy : float
        Principal point [px].
    distortion : tuple of 5 floats
        Brown–Conrady coefficients (k1, k2, p1, p2, k3); all zero for an ideal pinhole.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def matrix(self) -> NDArray:
        """The 3×3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distorted(self) -> bool:
        """Whether any distortion coefficient is non-zero."""
        return any(self.distortion)

    def project(self, p_camera: ArrayLike) -> NDArray:
        """Pixel coordinates (..., 2) (u, v) [px] of points (..., 3) [m] in the optical frame
        (z > 0), lens distortion applied."""
        p = np.asarray(p_camera, dtype=np.float64)
        x, y = p[..., 0] / p[..., 2], p[..., 1] / p[..., 2]
        if self.distorted:
            x, y = self._distort(x, y)
        return np.stack((self.fx * x + self.cx, self.fy * y + self.cy), axis=-1)

    def rays(self, u: ArrayLike, v: ArrayLike) -> NDArray:
        """View rays (..., 3) (x, y, 1) in the optical frame through pixels u, v (...,) [px],
        lens distortion undone: the point seen there at depth z [m] is z · ray."""
        x = (np.asarray(u, dtype=np.float64) - self.cx) / self.fx
        y = (np.asarray(v, dtype=np.float64) - self.cy) / self.fy
        if self.distorted:
            x, y = self._undistort(x, y)
        return np.stack(np.broadcast_arrays(x, y, np.ones_like(x)), axis=-1)

    def deproject(self, u: ArrayLike, v: ArrayLike, depth: ArrayLike) -> NDArray:
        """Points (..., 3) [m] in the optical frame seen at pixels u, v (...,) [px] at depth
        (...,) [m] along the optical axis."""
        return self.rays(u, v) * np.asarray(depth, dtype=np.float64)[..., None]

    def deproject_image(self, depth: ArrayLike) -> NDArray:
        """Points (H, W, 3) [m] in the optical frame of a depth image (H, W) [m] (a depth of 0
        stays at the origin)."""
        depth = np.asarray(depth, dtype=np.float64)
        v, u = np.mgrid[0 : depth.shape[0], 0 : depth.shape[1]]
        return self.deproject(u, v, depth)

    def _distort(self, x: NDArray, y: NDArray) -> tuple[NDArray, NDArray]:
        """Distorted normalised coordinates of undistorted ones x, y (...,)."""
        k1, k2, p1, p2, k3 = self.distortion
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xy = x * y
        return (
            x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy,
        )

    def _undistort(self, xd: NDArray, yd: NDArray) -> tuple[NDArray, NDArray]:
        """Undistorted normalised coordinates of distorted ones xd, yd (...,): the inverse of
        `_distort` by fixed-point iteration."""
        k1, k2, p1, p2, k3 = self.distortion
        x, y = xd.copy(), yd.copy()
        for _ in range(UNDISTORT_ITERATIONS):
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xy = x * y
            x = (xd - 2.0 * p1 * xy - p2 * (r2 + 2.0 * x * x)) / radial
            y = (yd - p1 * (r2 + 2.0 * y * y) - 2.0 * p2 * xy) / radial
        return x, y


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    """One capture.

    Parameters
    ----------
    color : ndarray, shape (H, W, 3), uint8
        RGB image.
    depth : ndarray, shape (H, W), float32
        Depth [m] along the optical axis, aligned to colour, 0 where invalid.
    intrinsics : CameraIntrinsics
        Of the colour image and the aligned depth.
    time : float
        When it was taken [s].
    T_base_camera : Pose, optional
        The optical frame (x right, y down, z forward) in the robot base frame, where known.
    extras : dict of str to ndarray
        What a source adds (the twin: ground-truth depth and segmentation).
    """

    color: NDArray
    depth: NDArray
    intrinsics: CameraIntrinsics
    time: float
    T_base_camera: Pose | None = None
    extras: dict[str, NDArray] = field(default_factory=dict)


class RGBDCamera(Device):
    """A colour + depth camera with depth aligned to colour."""

    @property
    @abstractmethod
    def intrinsics(self) -> CameraIntrinsics:
        """Intrinsics of the colour image (and the aligned depth)."""

    @abstractmethod
    def capture(self) -> RGBDFrame:
        """Take one frame."""
