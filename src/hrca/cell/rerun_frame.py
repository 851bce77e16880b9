"""A camera frame and the holes found in it, as rerun entities (`hrca.cell.rerun_layout`): the
camera's pose, its pinhole, the colour and depth images, the point cloud back-projected from
the depth, and each hole found (centre, axis, number and confidence) in 3-D and in the
image.

The point cloud is the valid depth on a grid of every `CLOUD_STRIDE`-th pixel (the bar, the
fixture and the table around them), and every pixel within `HOLE_NEIGHBOURHOOD` of a hole
found (the rims in full resolution), coloured by the image. Rerun's pinhole has no lens
distortion: the cloud is deprojected with the frame's distortion, the image drawn in 3-D
without it.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrca.cell.events import FrameCaptured
from hrca.cell.rerun_layout import (
    CAMERA,
    CLOUD,
    COLOR,
    DEPTH,
    HOLES,
    IMAGE,
    IMAGE_HOLES,
    xyzw,
)
from hrca.devices import RGBDFrame
from hrca.geometry import quat_rotate
from hrca.vision.detections import HoleDetections

#: Pixel step of the point cloud's grid.
CLOUD_STRIDE = 4
#: Around each hole found, every pixel within this distance [m] of its centre (at the hole's
#: depth) is in the cloud.
HOLE_NEIGHBOURHOOD = 0.02
#: Length of a hole's axis arrow [m].
AXIS_LENGTH = 0.03
#: Colours (RGB): the target hole, the others found.
TARGET_COLOUR, HOLE_COLOUR = (255, 140, 0), (0, 190, 255)


def cloud(
    frame: RGBDFrame,
    detections: HoleDetections,
    stride: int = CLOUD_STRIDE,
    neighbourhood: float = HOLE_NEIGHBOURHOOD,
) -> tuple[NDArray, NDArray]:
    """The point cloud of `frame`: points (M, 3) [m] in the optical frame and their colours
    (M, 3) uint8, from the valid depth (finite, > 0) on every `stride`-th pixel and within
    `neighbourhood` [m] of each hole in `detections`."""
    depth, k = frame.depth, frame.intrinsics
    v, u = np.mgrid[0 : depth.shape[0], 0 : depth.shape[1]]
    keep = (u % stride == 0) & (v % stride == 0)
    for hole in detections.holes:
        centre = hole.T_camera_hole.position
        if centre[2] <= 0.0:
            continue
        cu, cv = k.project(centre)
        radius = k.fx * neighbourhood / centre[2]
        keep |= (u - cu) ** 2 + (v - cv) ** 2 <= radius**2
    keep &= np.isfinite(depth) & (depth > 0.0)
    points = k.deproject(u[keep], v[keep], depth[keep])
    return points, frame.color[keep]


def log_frame(recording: Any, rerun: ModuleType, event: FrameCaptured) -> None:
    """Log `event`'s frame and its holes at the recording's current time: camera pose (where
    the frame has T_base_camera), pinhole, colour, depth (meter = 1: depth in metres), cloud,
    and the holes found (3-D where they have T_base_hole, 2-D always)."""
    frame, k = event.frame, event.frame.intrinsics
    if frame.T_base_camera is not None:
        T = frame.T_base_camera
        recording.log(
            CAMERA, rerun.Transform3D(translation=T.position, quaternion=xyzw(T.quaternion))
        )
    recording.log(
        IMAGE,
        rerun.Pinhole(
            image_from_camera=k.matrix(),
            resolution=[k.width, k.height],
            camera_xyz=rerun.ViewCoordinates.RDF,
            image_plane_distance=0.1,
        ),
    )
    recording.log(COLOR, rerun.Image(frame.color))
    recording.log(DEPTH, rerun.DepthImage(frame.depth, meter=1.0))
    points, colours = cloud(frame, event.detections)
    recording.log(CLOUD, rerun.Points3D(points, colors=colours, radii=0.0006))
    _log_holes(recording, rerun, event)


def _log_holes(recording: Any, rerun: ModuleType, event: FrameCaptured) -> None:
    holes = event.detections.holes
    labels = [
        f"{'?' if h.index is None else h.index}"
        f"{' target' if h.index is not None and h.index == event.target else ''}"
        f" ({h.confidence:.2f})"
        for h in holes
    ]
    colours = [
        TARGET_COLOUR if h.index is not None and h.index == event.target else HOLE_COLOUR
        for h in holes
    ]
    in_base = [i for i, h in enumerate(holes) if h.T_base_hole is not None]
    centres = np.array([holes[i].T_base_hole.position for i in in_base]).reshape(-1, 3)
    quaternions = np.array([holes[i].T_base_hole.quaternion for i in in_base]).reshape(-1, 4)
    recording.log(
        HOLES,
        rerun.Points3D(
            centres,
            radii=[holes[i].radius for i in in_base],
            colors=[colours[i] for i in in_base],
            labels=[labels[i] for i in in_base],
        ),
        rerun.Arrows3D(
            origins=centres,
            vectors=AXIS_LENGTH * quat_rotate(quaternions, np.array([0.0, 0.0, 1.0])),
            colors=[colours[i] for i in in_base],
        ),
    )
    pixels = np.array([event.frame.intrinsics.project(h.T_camera_hole.position) for h in holes])
    recording.log(
        IMAGE_HOLES,
        rerun.Points2D(pixels.reshape(-1, 2), radii=4.0, colors=colours, labels=labels),
    )
