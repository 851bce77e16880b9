"""A classical baseline for the learned detector: hole openings found with OpenCV, then the
same 3-D step (`hrca.vision.localize`).

An opening is darker than the surface around it (its wall is turned away from the light, and
what lies below the bar is farther away). `find_openings`:

1. takes the grey image's morphological black-hat with an elliptic kernel wider than any
   opening (``kernel_px``): the closing fills dark spots smaller than the kernel, and the
   difference keeps just those spots, whatever the brightness of the surface;
2. visits its local maxima above ``min_contrast`` grey levels, strongest first;
3. around each, thresholds the black-hat at ``edge_level`` of the peak (the rim at half
   contrast, independent of the lighting), keeps the component at the peak (dropped when it
   reaches the border of a window twice the kernel wide: a large dark region), fills it,
   and fits an ellipse to its contour (`cv2.fitEllipse`);
4. rejects shapes that are no opening: area outside [min_area_px, max_area_px], an ellipse
   flatter than ``min_axis_ratio``, solidity below ``min_solidity``, or an area that differs
   from the ellipse's by more than ``max_ellipse_misfit`` (checkerboard corners, edges of
   the fixture, shadows).

The masks go to `localize_holes`, whose plane, radius and opening-depth checks reject what
is left (dark spots on a flat surface, openings of the wrong size). `detect_holes` does both.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from hrca.devices import RGBDFrame
from hrca.errors import InvalidInputError
from hrca.vision.detections import BarPrior, HoleDetections, LocalizeSettings
from hrca.vision.localize import localize_holes


@dataclass(frozen=True)
class ClassicalSettings:
    """Parameters of `find_openings` (pixels and 8-bit grey levels)."""

    kernel_px: int = 21
    min_contrast: float = 12.0
    edge_level: float = 0.3
    min_area_px: int = 12
    max_area_px: int = 1500
    min_axis_ratio: float = 0.35
    min_solidity: float = 0.85
    max_ellipse_misfit: float = 0.3

    def __post_init__(self) -> None:
        checks = {
            "kernel_px": self.kernel_px >= 3,
            "min_contrast": self.min_contrast > 0.0,
            "edge_level": 0.0 < self.edge_level < 1.0,
            "min_area_px": self.min_area_px >= 5,
            "max_area_px": self.max_area_px > self.min_area_px,
            "min_axis_ratio": 0.0 < self.min_axis_ratio <= 1.0,
            "min_solidity": 0.0 < self.min_solidity <= 1.0,
            "max_ellipse_misfit": self.max_ellipse_misfit > 0.0,
        }
        for name, ok in checks.items():
            if not ok:
                raise InvalidInputError(
                    f"ClassicalSettings.{name} is out of range: {getattr(self, name)!r}"
                )


@dataclass(frozen=True, eq=False)
class Opening:
    """One dark elliptic spot.

    Attributes
    ----------
    mask : (H, W) bool array
        Its pixels.
    ellipse : tuple
        OpenCV's rotated rectangle ((u, v) centre [px], (width, height) [px], angle [deg]).
    contrast : float
        Peak black-hat value [grey levels].
    """

    mask: NDArray
    ellipse: tuple
    contrast: float


def _check_color(color: object) -> NDArray:
    if not isinstance(color, np.ndarray) or color.ndim != 3 or color.shape[2] != 3:
        got = color.shape if isinstance(color, np.ndarray) else type(color).__name__
        raise InvalidInputError(f"colour must be an (H, W, 3) RGB array, got {got}")
    if color.dtype != np.uint8:
        raise InvalidInputError(f"colour must be uint8, got {color.dtype}")
    return color


def find_openings(color: NDArray, settings: ClassicalSettings | None = None) -> list[Opening]:
    """Dark elliptic spots of an RGB image (H, W, 3) uint8 that may be hole openings, in
    order of decreasing contrast.

    Raises
    ------
    InvalidInputError
        If the image is not (H, W, 3) uint8.
    """
    settings = settings or ClassicalSettings()
    grey = cv2.cvtColor(_check_color(color), cv2.COLOR_RGB2GRAY)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (settings.kernel_px,) * 2)
    blackhat = cv2.morphologyEx(grey, cv2.MORPH_BLACKHAT, kernel).astype(np.float32)
    smooth = cv2.GaussianBlur(blackhat, (3, 3), 0.0)
    peaks = (smooth == ndimage.maximum_filter(smooth, size=5)) & (smooth > settings.min_contrast)
    rows, cols = np.nonzero(peaks)
    order = np.argsort(-smooth[rows, cols])
    h, w = grey.shape
    half = settings.kernel_px
    taken = np.zeros((h, w), dtype=bool)
    openings = []
    for row, col in zip(rows[order], cols[order], strict=True):
        if taken[row, col]:
            continue
        r0, r1 = max(row - half, 0), min(row + half + 1, h)
        c0, c1 = max(col - half, 0), min(col + half + 1, w)
        window = smooth[r0:r1, c0:c1]
        peak = float(smooth[row, col])
        labels, _ = ndimage.label(window > settings.edge_level * peak)
        spot = labels == labels[row - r0, col - c0]
        taken[r0:r1, c0:c1] |= spot
        if spot[0].any() or spot[-1].any() or spot[:, 0].any() or spot[:, -1].any():
            continue  # wider than the window: a dark region, not an opening
        opening = _as_opening(ndimage.binary_fill_holes(spot), (r0, c0), (h, w), peak, settings)
        if opening is not None:
            openings.append(opening)
    openings.sort(key=lambda o: -o.contrast)
    return openings


def _as_opening(
    spot: NDArray,
    corner: tuple[int, int],
    shape: tuple[int, int],
    contrast: float,
    settings: ClassicalSettings,
) -> Opening | None:
    """The spot (a window of the image at `corner` (row, col)) if it is shaped like an
    opening, else None."""
    area = int(np.count_nonzero(spot))
    if not settings.min_area_px <= area <= settings.max_area_px:
        return None
    contours, _ = cv2.findContours(spot.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(contours, key=len)
    if len(contour) < 5:
        return None
    hull = cv2.contourArea(cv2.convexHull(contour))
    (cu, cv), (a, b), angle = cv2.fitEllipse(contour)
    ellipse_area = np.pi * a * b / 4.0
    if (
        min(a, b) < settings.min_axis_ratio * max(a, b)
        or (hull > 0.0 and cv2.contourArea(contour) / hull < settings.min_solidity)
        or abs(area - ellipse_area) > settings.max_ellipse_misfit * ellipse_area
    ):
        return None
    r0, c0 = corner
    mask = np.zeros(shape, dtype=bool)
    mask[r0 : r0 + spot.shape[0], c0 : c0 + spot.shape[1]] = spot
    return Opening(mask, ((cu + c0, cv + r0), (a, b), angle), contrast)


def detect_holes(
    frame: RGBDFrame,
    settings: ClassicalSettings | None = None,
    localize: LocalizeSettings | None = None,
    prior: BarPrior | None = None,
) -> HoleDetections:
    """Holes of an RGB-D frame by the classical baseline: `find_openings` on its colour,
    then `localize_holes` on its depth (in the base frame when the frame has extrinsics).
    Each hole's ``mask_index`` is its opening's position in `find_openings`' list.

    Raises
    ------
    InvalidInputError
        If the colour or the depth is malformed.
    """
    openings = find_openings(frame.color, settings)
    return localize_holes(
        [o.mask for o in openings],
        frame.depth,
        frame.intrinsics,
        frame.T_base_camera,
        localize,
        prior,
    )
