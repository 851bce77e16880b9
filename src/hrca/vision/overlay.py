"""An overlay of what was found on the colour frame: each hole's rim (its circle projected
into the image), its index and its position in the base frame [mm]."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from hrca.devices import RGBDFrame
from hrca.vision.detections import HoleDetections

_COLOURS = ((255, 80, 40), (40, 200, 60), (60, 120, 255), (230, 200, 40))


def draw_detections(frame: RGBDFrame, detections: HoleDetections) -> NDArray:
    """The frame's colour (H, W, 3) uint8 RGB with the found holes drawn on it."""
    image = np.ascontiguousarray(frame.color.copy())
    angles = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
    for n, hole in enumerate(detections.holes):
        colour = _COLOURS[(hole.index if hole.index is not None else n) % len(_COLOURS)]
        circle = np.stack(
            [hole.radius * np.cos(angles), hole.radius * np.sin(angles), np.zeros_like(angles)],
            axis=1,
        )
        points = hole.T_camera_hole.transform(circle)
        uv = frame.intrinsics.project(points)
        cv2.polylines(image, [np.round(uv).astype(np.int32)], True, colour, 1, cv2.LINE_AA)
        label = "?" if hole.index is None else str(hole.index)
        if hole.T_base_hole is not None:
            x, y, z = 1000 * hole.T_base_hole.position
            label += f" ({x:.1f}, {y:.1f}, {z:.1f}) mm"
        anchor = (int(uv[:, 0].max()) + 4, int(uv[:, 1].min()) - 4)
        cv2.putText(image, label, anchor, cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1, cv2.LINE_AA)
    return image
