"""Labels of hole openings from the geometry: the rim of a hole projected into the image, and
the part of its opening that the camera sees (`hrca.vision.synthesis` labels its frames so).

A hole's rim is a circle of the hole radius in the bar's top face, projected as a
`RIM_POINTS`-point polygon (`hrca.devices.CameraIntrinsics.project`); a pixel of the opening
counts as seen where the true depth is not in front of the top face's plane (so the gripper,
the bolt or the bar itself occlude). Frames: the camera's optical frame (x right, y down,
z forward). Units: m, px.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.devices import CameraIntrinsics
from hrca.geometry import Pose
from hrca.vision.labelme import HOLE_LABEL, Shape, mask_polygon

#: Points of a projected rim polygon.
RIM_POINTS = 64


@dataclass(frozen=True, eq=False)
class ProjectedRim:
    """A hole's rim seen by the camera.

    Parameters
    ----------
    polygon : (N, 2) array
        The projected rim [px], (u, v) = (column, row).
    centre_camera : (3,) array
        Centre of the opening [m] in the optical frame (a point of its plane).
    normal_camera : (3,) array
        Unit normal of the opening's plane out of the bar, in the optical frame.
    intrinsics : CameraIntrinsics
        Of the image, to cast rays.
    """

    polygon: NDArray
    centre_camera: NDArray
    normal_camera: NDArray
    intrinsics: CameraIntrinsics

    @property
    def faces_camera(self) -> bool:
        """Whether the camera is on the open side of the top face."""
        return bool(np.dot(self.normal_camera, self.centre_camera) < 0.0)

    def plane_depth(self, u: NDArray, v: NDArray) -> NDArray:
        """Depth of the opening's plane seen at some pixels.

        Parameters
        ----------
        u, v : arrays of one shape
            Pixel coordinates [px] (column, row).

        Returns
        -------
        array
            Depth [m] along the optical axis, inf where the ray is parallel to the plane.
        """
        denominator = self.intrinsics.rays(u, v) @ self.normal_camera
        with np.errstate(divide="ignore"):
            return np.where(
                np.abs(denominator) > 1e-12,
                np.dot(self.normal_camera, self.centre_camera) / denominator,
                np.inf,
            )


def hole_rim(T_camera_hole: Pose, radius: float, intrinsics: CameraIntrinsics) -> ProjectedRim:
    """Project a hole's rim circle into the image.

    Parameters
    ----------
    T_camera_hole : Pose
        The hole frame in the optical frame (the rim in its xy plane).
    radius : float
        Radius of the rim [m].
    intrinsics : CameraIntrinsics
        Of the image.

    Returns
    -------
    ProjectedRim
        With `RIM_POINTS` points (those behind the camera clamped to 1 µm in front of it).
    """
    angles = np.linspace(0.0, 2.0 * np.pi, RIM_POINTS, endpoint=False)
    circle = np.column_stack(
        (radius * np.cos(angles), radius * np.sin(angles), np.zeros_like(angles))
    )
    p = T_camera_hole.transform(circle)
    p[:, 2] = np.maximum(p[:, 2], 1e-6)
    polygon = intrinsics.project(p)
    normal = T_camera_hole.rotation_matrix[:, 2]
    return ProjectedRim(polygon, T_camera_hole.position.copy(), normal, intrinsics)


def label_hole(
    index: int, rim: ProjectedRim, depth_true: NDArray, min_visible: float
) -> tuple[Shape | None, float]:
    """The labelme shape of a hole and the visible fraction of its opening.

    A pixel of the opening is seen where nothing lies in front of the opening's plane
    (true depth ≥ plane depth − 1 mm, or nothing seen); the fraction is over the pixels of
    the projected opening, or its area where it leaves the image.

    Parameters
    ----------
    index : int
        The hole's index along the bar (the shape's group_id).
    rim : ProjectedRim
        Its projected rim.
    depth_true : (H, W) array
        Noise-free depth [m] of the frame, 0 where nothing is seen.
    min_visible : float
        The least visible fraction that gets a shape.

    Returns
    -------
    shape : Shape or None
        The outline of the opening (of its visible part where it is occluded or leaves the
        image); None below `min_visible`, for an opening of under 4 px, or one that faces
        away.
    fraction : float
        The visible fraction of the opening.
    """
    height, width = depth_true.shape
    area = 0.5 * abs(
        float(
            np.dot(rim.polygon[:, 0], np.roll(rim.polygon[:, 1], 1))
            - np.dot(rim.polygon[:, 1], np.roll(rim.polygon[:, 0], 1))
        )
    )
    if not rim.faces_camera or area < 4.0:
        return None, 0.0
    inside = Shape(HOLE_LABEL, rim.polygon, group_id=index).mask(height, width)
    v, u = np.nonzero(inside)
    z = depth_true[v, u]
    seen = (z <= 0.0) | (z >= rim.plane_depth(u.astype(float), v.astype(float)) - 0.001)
    visible = np.zeros_like(inside)
    visible[v[seen], u[seen]] = True
    in_image = (
        rim.polygon.min() >= 0.0
        and np.all(rim.polygon[:, 0] <= width - 1)
        and np.all(rim.polygon[:, 1] <= height - 1)
    )
    whole = len(v) if in_image else max(area, len(v))
    fraction = float(np.count_nonzero(seen)) / max(whole, 1)
    if fraction < min_visible or np.count_nonzero(seen) < 4:
        return None, fraction
    polygon = rim.polygon if in_image and np.all(seen) else mask_polygon(visible)
    return Shape(HOLE_LABEL, polygon, group_id=index), fraction
