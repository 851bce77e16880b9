"""Where in a frame the hole detector needs to look: the region of what stands above the
table (from depth and the camera's extrinsics), or the region around holes already found.

The bar stands on its fixture above the table, so every pixel that sees it sees a point
higher than the table top by the fixture's height. `region_from_depth` deprojects a
subsampled depth image into the base frame, keeps the pixels at least ``min_height`` above
the table (``table_height``, base z), drops connected specks of fewer than ``min_pixels``
(depth noise, flying pixels) and returns the bounding box of the rest with a margin, its
edges moved out to multiples of 32 px (the model's coarsest stride: the crop then sees the
frame at the same phase as the whole frame does, and the model pads its input to such
sizes anyway). The gripper or the arm in view is above the table
too and widens the region: the region is a speed-up, never a filter the holes could miss.

Regions are `Region`: (u0, v0, u1, v1) [px], half-open (`hrca.vision.model.detect` takes
one).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.devices import CameraIntrinsics
from hrca.errors import InvalidInputError
from hrca.geometry import Pose
from hrca.validation import float_in, positive_float, positive_int

#: A region of a frame: (u0, v0, u1, v1) [px], the columns u0 ≤ u < u1, rows v0 ≤ v < v1.
Region = tuple[int, int, int, int]

#: The model's input is padded to a multiple of this [px].
ALIGN = 32


@dataclass(frozen=True)
class RegionSettings:
    """How `region_from_depth` finds the region.

    Attributes
    ----------
    table_height : float
        Base z of the table top [m] (the twin's table is at 0).
    min_height : float
        Pixels that see points at least this far above the table [m] count.
    margin_px : int
        Added around the box of the pixels that count [px].
    stride : int
        The depth image is read every `stride` pixels.
    min_pixels : int
        Connected groups of fewer (subsampled) pixels are dropped.
    """

    table_height: float = 0.0
    min_height: float = 0.02
    margin_px: int = 24
    stride: int = 4
    min_pixels: int = 12

    def __post_init__(self) -> None:
        float_in("table_height [m]", self.table_height, -10.0, 10.0)
        positive_float("min_height [m]", self.min_height)
        positive_int("margin_px", self.margin_px)
        positive_int("stride", self.stride)
        positive_int("min_pixels", self.min_pixels)


def region_from_depth(
    depth: NDArray,
    intrinsics: CameraIntrinsics,
    T_base_camera: Pose,
    settings: RegionSettings | None = None,
) -> Region | None:
    """The region of the frame that sees what stands above the table (module docstring).

    Parameters
    ----------
    depth : (H, W) float array
        Depth along the optical axis [m], 0 where invalid (checked by the caller).
    intrinsics : CameraIntrinsics
        Of the image.
    T_base_camera : Pose
        The optical frame in the base frame.
    settings : RegionSettings, optional
        Default `RegionSettings()`.

    Returns
    -------
    (u0, v0, u1, v1) [px], or None where nothing stands above the table.
    """
    settings = settings or RegionSettings()
    s = settings.stride
    z = depth[::s, ::s]
    v, u = np.mgrid[0 : depth.shape[0] : s, 0 : depth.shape[1] : s]
    points = intrinsics.rays(u, v) * z[..., None]
    height = points @ T_base_camera.rotation_matrix[2] + T_base_camera.position[2]
    above = (z > 0.0) & (height >= settings.table_height + settings.min_height)
    count, _, stats, _ = cv2.connectedComponentsWithStats(above.astype(np.uint8), 8)
    keep = [k for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= settings.min_pixels]
    if not keep:
        return None
    boxes = stats[keep]
    c0 = int(boxes[:, cv2.CC_STAT_LEFT].min())
    r0 = int(boxes[:, cv2.CC_STAT_TOP].min())
    c1 = int((boxes[:, cv2.CC_STAT_LEFT] + boxes[:, cv2.CC_STAT_WIDTH]).max())
    r1 = int((boxes[:, cv2.CC_STAT_TOP] + boxes[:, cv2.CC_STAT_HEIGHT]).max())
    box = (c0 * s, r0 * s, (c1 - 1) * s + 1, (r1 - 1) * s + 1)  # the sampled pixels' extent
    return grow_region(box, settings.margin_px + s, depth.shape[0], depth.shape[1])


def region_around(pixels: ArrayLike, margin_px: int, height: int, width: int) -> Region:
    """The region holding `pixels` (N, 2) (u, v) [px] with `margin_px` around them (e.g. the
    holes found in the last frame, the margin covering the bar's motion since), its edges
    on multiples of 32 px.

    Raises
    ------
    InvalidInputError
        If `pixels` is not a non-empty finite (N, 2) array.
    """
    pixels = np.asarray(pixels, dtype=np.float64)
    if pixels.ndim != 2 or pixels.shape[1] != 2 or len(pixels) == 0:
        raise InvalidInputError(f"pixels must be a non-empty (N, 2) array, got {pixels.shape}")
    if not np.all(np.isfinite(pixels)):
        raise InvalidInputError("pixels must be finite")
    u0, v0 = np.floor(pixels.min(axis=0)).astype(int)
    u1, v1 = np.floor(pixels.max(axis=0)).astype(int) + 1
    return grow_region((int(u0), int(v0), int(u1), int(v1)), margin_px, height, width)


def grow_region(box: Region, margin_px: int, height: int, width: int) -> Region:
    """`box` (u0, v0, u1, v1) [px] with `margin_px` on each side, clipped to the (height,
    width) frame, its edges moved out to multiples of `ALIGN` (or the frame's edge)."""
    u0, v0, u1, v1 = box
    u0, v0, u1, v1 = u0 - margin_px, v0 - margin_px, u1 + margin_px, v1 + margin_px
    u0, u1 = _aligned(u0, u1, width)
    v0, v1 = _aligned(v0, v1, height)
    return u0, v0, u1, v1


def _aligned(low: int, high: int, size: int) -> tuple[int, int]:
    """[low, high) clipped to [0, size) with both ends moved out to multiples of ALIGN (or
    the frame's edge): a crop that starts on the model's coarsest stride sees the frame at
    the same phase as the whole frame does, so its features inside are the whole frame's
    (but near the crop's edges, where the zero padding differs)."""
    low, high = max(low, 0), min(high, size)
    if high <= low:  # wholly outside: the nearest edge
        low, high = (0, 1) if high <= 0 else (size - 1, size)
    return low // ALIGN * ALIGN, min(-(-high // ALIGN) * ALIGN, size)
