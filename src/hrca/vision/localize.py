"""Hole poses from instance masks and aligned depth: plane, rim rays, circle.

The settings and results are in `hrca.vision.detections`, the plane and circle fits in
`hrca.vision.fitting`. For each mask of a hole opening (H, W bool, from the Mask R-CNN or
the classical detector), `localize_hole`

1. deprojects a ring of pixels just outside the mask (``ring_gap_px`` < distance to the mask
   ≤ ``ring_gap_px + ring_width_px``) with their own depth: points on the bar's top face,
   plus outliers (depth holes are skipped; flying pixels at the rim, the hole's wall where
   the mask is too small);
2. fits that face as a plane robustly (`fit_plane`): the ring is cut into angular sectors,
   the median point of each sector is a robust sample, every triple of sector medians is a
   plane hypothesis, the one with the most points within ``plane_threshold`` wins and is
   refined by least squares on its inliers (deterministic: no random sampling);
3. takes the rim as the cracks between mask and non-mask pixels: the midpoint of every pair
   of 4-neighbours with one pixel in and one out. Mask pixels are pixel *centres* inside the
   opening, so the mask's own boundary pixels lie about half a pixel inside the true rim;
   the crack midpoints do not (their bias is measured in docs/localization.md);
4. casts the rays through those points onto the plane (`rays_onto_plane`; their own depth
   is worse: the rim's depth is where flying pixels are), and fits a circle in the plane
   (`fit_circle_in_plane`: algebraic fit with Taubin's gradient normalisation, then once more
   without points off by more than three robust standard deviations, e.g. where the rim is
   hidden);
5. reports centre, axis (plane normal, towards the camera, i.e. out of the bar), radius, the
   rms rim residual and a confidence, and moves the pose to the base frame.

`localize_holes` does this for all masks of a frame and numbers the holes along the bar
(`number_holes`); where the prior gives the bar's hole radius, the numbered holes are then
fitted jointly to the bar's geometry (`hrca.vision.bar_fit`).

Numbering convention: the found centres are ordered by their projection on the line through
them (the principal axis of the centres), and hole 0 is the first one along that line. The
line has two directions and the image alone cannot tell them apart (the bar is symmetric):
the direction is chosen so that it points along ``BarPrior.direction``, a unit vector in the
base frame that the cell's configuration gives (in the twin, and by default, base +x: the
stationary gripper holds the bar's −x end, and hole 0 is the hole nearest to it). This is
right while the bar stays within ±90° of that direction (the twin turns it by at most 20°).
With fewer holes found than the bar has, the hole spacing tells how many were skipped
between two found ones, but not at the ends: ``HoleDetections.numbered`` is then False and
the indices count from 0.

Frames: the camera frame is the optical frame (x right, y down, z forward); a hole frame has
its origin at the centre of the opening on the top face, z along the hole axis out of the
bar, x along the bar in the numbering direction. Units: m, px.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import cv2
import numpy as np
from numpy.typing import NDArray

from hrca.devices import CameraIntrinsics
from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_from_matrix
from hrca.vision.bar_fit import fit_bar
from hrca.vision.detections import (
    BarPrior,
    HoleDetections,
    HoleEstimate,
    HoleNotFound,
    LocalizeSettings,
)
from hrca.vision.fitting import fit_circle_in_plane, fit_plane, rays_onto_plane


def check_depth(depth: object, intrinsics: CameraIntrinsics) -> NDArray:
    """Check a depth image.

    Parameters
    ----------
    depth : object
        Should be a floating-point (H, W) array [m], 0 where invalid.
    intrinsics : CameraIntrinsics
        Of the image (H = height, W = width).

    Returns
    -------
    (H, W) float64 array
        The depth [m], 0 = invalid.

    Raises
    ------
    InvalidInputError
        If depth is not a floating-point (H, W) array of the intrinsics' size, or holds
        NaN, Inf or negative values.
    """
    h, w = intrinsics.height, intrinsics.width
    if not isinstance(depth, np.ndarray):
        raise InvalidInputError(f"depth must be a numpy array, got {type(depth).__name__}")
    if depth.shape != (h, w):
        raise InvalidInputError(f"depth must have shape ({h}, {w}), got {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise InvalidInputError(
            f"depth must be floating point [m], got {depth.dtype} (convert a 16-bit depth "
            "image by its depth unit first)"
        )
    if not np.all(np.isfinite(depth)):
        raise InvalidInputError("depth holds NaN or Inf (invalid pixels must be 0)")
    if np.any(depth < 0.0):
        raise InvalidInputError("depth holds negative values (invalid pixels must be 0)")
    return np.asarray(depth, dtype=np.float64)


def _check_mask(mask: object, shape: tuple[int, int]) -> NDArray:
    """A mask of `shape` as bool (0/1 integers accepted); InvalidInputError otherwise."""
    if not isinstance(mask, np.ndarray) or mask.shape != shape:
        got = mask.shape if isinstance(mask, np.ndarray) else type(mask).__name__
        raise InvalidInputError(f"a mask must be a {shape} array, got {got}")
    if mask.dtype != bool:
        if not (np.issubdtype(mask.dtype, np.integer) and np.all((mask == 0) | (mask == 1))):
            raise InvalidInputError(f"a mask must be bool (or 0/1), got {mask.dtype}")
        mask = mask.astype(bool)
    return mask


def _rim_pixels(mask: NDArray) -> NDArray:
    """Crack midpoints (N, 2) (u, v) [px] between 4-neighbours of which one is in the mask."""
    right = mask[:, 1:] != mask[:, :-1]
    down = mask[1:, :] != mask[:-1, :]
    rows, cols = np.nonzero(right)
    horizontal = np.column_stack((cols + 0.5, rows))
    rows, cols = np.nonzero(down)
    vertical = np.column_stack((cols, rows + 0.5))
    return np.concatenate((horizontal, vertical)).astype(np.float64)


def hole_frame(centre: NDArray, axis: NDArray, along: NDArray) -> Pose:
    """A pose at `centre` (3,) with z = `axis` (3,, unit) and x = `along` (3,) made orthogonal
    to it (any perpendicular where `along` is parallel to the axis)."""
    x = along - (along @ axis) * axis
    if np.linalg.norm(x) < 1e-6:  # along ∥ axis: any perpendicular
        x = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    rotation = np.column_stack((x, np.cross(axis, x), axis))
    return Pose(centre, quat_from_matrix(rotation))


def localize_hole(
    mask: NDArray,
    depth: NDArray,
    intrinsics: CameraIntrinsics,
    T_base_camera: Pose | None = None,
    settings: LocalizeSettings | None = None,
    mask_index: int = 0,
) -> HoleEstimate | HoleNotFound:
    """The hole under one mask (see the module docstring for the method).

    Parameters
    ----------
    mask : (H, W) bool array
        Pixels that see into the hole's opening.
    depth : (H, W) float array
        Depth aligned to the mask [m] along the optical axis, 0 where invalid.
    intrinsics : CameraIntrinsics
        Of the image (H = height, W = width).
    T_base_camera : Pose, optional
        Optical frame in the base frame; without it T_base_hole is None.
    settings : LocalizeSettings, optional
        Thresholds of the fit (default: `LocalizeSettings()`).
    mask_index : int
        Stored in the result.

    Returns
    -------
    HoleEstimate, or HoleNotFound saying why (a mask too small, no valid depth or no plane
    around it, a degenerate rim, an implausible radius).

    Raises
    ------
    InvalidInputError
        If the depth or the mask is malformed (see `check_depth`).
    """
    depth = check_depth(depth, intrinsics)
    mask = _check_mask(mask, depth.shape)
    return _localize(
        mask, depth, intrinsics, T_base_camera, settings or LocalizeSettings(), mask_index
    )


def _localize(
    mask: NDArray,
    depth: NDArray,
    intrinsics: CameraIntrinsics,
    T_base_camera: Pose | None,
    settings: LocalizeSettings,
    mask_index: int,
) -> HoleEstimate | HoleNotFound:
    pixels = int(np.count_nonzero(mask))

    def miss(reason: str) -> HoleNotFound:
        return HoleNotFound(reason, pixels, mask_index)

    if pixels < settings.min_mask_pixels:
        return miss(f"mask too small ({pixels} px < {settings.min_mask_pixels})")
    rows, cols = np.nonzero(mask)
    reach = int(np.ceil(settings.ring_gap_px + settings.ring_width_px)) + 1
    h, w = mask.shape
    r0, r1 = max(rows.min() - reach, 0), min(rows.max() + reach + 1, h)
    c0, c1 = max(cols.min() - reach, 0), min(cols.max() + reach + 1, w)
    window = mask[r0:r1, c0:c1]
    distance = cv2.distanceTransform((~window).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5)
    z = depth[r0:r1, c0:c1]
    ring = (distance > settings.ring_gap_px) & (
        distance <= settings.ring_gap_px + settings.ring_width_px
    )
    ring &= z > 0.0
    ring_rows, ring_cols = np.nonzero(ring)
    if len(ring_rows) < settings.min_ring_points:
        return miss(
            f"no valid depth around the mask ({len(ring_rows)} ring pixels with depth "
            f"< {settings.min_ring_points})"
        )
    u, v = ring_cols + c0, ring_rows + r0
    points = intrinsics.rays(u, v) * z[ring_rows, ring_cols][:, None]
    angles = np.arctan2(v - rows.mean(), u - cols.mean())
    plane = fit_plane(points, angles, settings.plane_threshold)
    if plane is None or plane.fraction < settings.min_inlier_fraction:
        fraction = 0.0 if plane is None else plane.fraction
        return miss(f"no plane around the mask ({fraction:.0%} of the ring on the best plane)")
    if settings.min_opening_depth > 0.0:
        inside = window & (z > 0.0)
        if np.count_nonzero(inside) >= 3:
            in_rows, in_cols = np.nonzero(inside)
            p_inside = intrinsics.rays(in_cols + c0, in_rows + r0) * z[inside][:, None]
            behind = float(np.median(plane.offset - p_inside @ plane.normal))
            if behind < settings.min_opening_depth:
                return miss(
                    f"no opening: the inside of the mask is {behind * 1e3:.1f} mm behind the "
                    f"surface (< {settings.min_opening_depth * 1e3:.1f} mm)"
                )
    rim = _rim_pixels(window) + np.array([c0, r0])
    rim_points = rays_onto_plane(intrinsics.rays(rim[:, 0], rim[:, 1]), plane)
    if rim_points is None:
        return miss("the plane around the mask is seen edge-on")
    try:
        centre_camera, radius, residuals = fit_circle_in_plane(rim_points, plane.normal)
    except InvalidInputError as error:
        return miss(f"no circle through the rim ({error})")
    if not settings.min_radius <= radius <= settings.max_radius:
        return miss(
            f"radius {radius * 1e3:.2f} mm outside [{settings.min_radius * 1e3:.2f}, "
            f"{settings.max_radius * 1e3:.2f}] mm"
        )
    rms = float(np.sqrt(np.mean(residuals**2)))
    pixel_size = centre_camera[2] / intrinsics.fx  # footprint of a pixel there [m]
    confidence = plane.fraction * np.exp(
        -0.5 * (rms / pixel_size / settings.residual_scale_px) ** 2
    )
    T_camera_hole = hole_frame(centre_camera, plane.normal, np.array([1.0, 0.0, 0.0]))
    return HoleEstimate(
        T_camera_hole=T_camera_hole,
        T_base_hole=None if T_base_camera is None else T_base_camera @ T_camera_hole,
        radius=radius,
        rms_residual=rms,
        n_points=len(residuals),
        plane_rms=plane.rms,
        plane_inliers=plane.inliers,
        confidence=float(confidence),
        mask_pixels=pixels,
        mask_index=mask_index,
    )


def localize_holes(
    masks: Sequence[NDArray] | NDArray,
    depth: NDArray,
    intrinsics: CameraIntrinsics,
    T_base_camera: Pose | None = None,
    settings: LocalizeSettings | None = None,
    prior: BarPrior | None = None,
) -> HoleDetections:
    """The holes of one frame from its instance masks, numbered along the bar.

    Parameters
    ----------
    masks : sequence of (H, W) bool arrays, or (N, H, W) array
        One mask per detected opening (none: an empty result).
    depth, intrinsics, T_base_camera, settings
        As for `localize_hole`.
    prior : BarPrior, optional
        Hole count, spacing, numbering direction and, for the joint fit of the holes to the
        bar, hole radius (see `number_holes`).

    Returns
    -------
    HoleDetections
        The holes found, numbered, and the masks that gave none.

    Raises
    ------
    InvalidInputError
        If the depth or a mask is malformed.
    """
    depth = check_depth(depth, intrinsics)
    settings = settings or LocalizeSettings()
    if isinstance(masks, np.ndarray) and masks.ndim == 3:
        masks = list(masks)
    found, misses = [], []
    for k, mask in enumerate(masks):
        result = _localize(
            _check_mask(mask, depth.shape), depth, intrinsics, T_base_camera, settings, k
        )
        (found if isinstance(result, HoleEstimate) else misses).append(result)
    return number_holes(found, misses, prior, T_base_camera is not None, settings)


def number_holes(
    found: Sequence[HoleEstimate],
    misses: Sequence[HoleNotFound] = (),
    prior: BarPrior | None = None,
    in_base: bool = True,
    settings: LocalizeSettings | None = None,
) -> HoleDetections:
    """Number holes along the bar (see the module docstring) and turn each hole frame's x
    axis along the bar; where the prior gives the hole radius, fit them jointly to the bar.

    Parameters
    ----------
    found : sequence of HoleEstimate
        The holes of one frame, in any order.
    misses : sequence of HoleNotFound
        The masks of the frame that gave none (passed on).
    prior : BarPrior, optional
        Hole count, spacing, numbering direction and hole radius (default: `BarPrior()`).
    in_base : bool
        Number in the base frame (every hole has T_base_hole), else in the camera frame.
    settings : LocalizeSettings, optional
        The joint fit's tolerances (default: `LocalizeSettings()`).

    Returns
    -------
    HoleDetections
        The `prior.n_holes` most confident holes, numbered and sorted by index; the others
        become misses ("surplus"). With ``prior.hole_radius`` given, two holes or more and
        a consistent numbering (distinct steps of the spacing within the bar), ``bar`` is
        their joint fit (`hrca.vision.bar_fit.fit_bar`), and where it is consistent the
        holes' poses are the fit's.
    """
    prior = prior or BarPrior()
    ranked = sorted(found, key=lambda h: -h.confidence)
    kept, surplus = ranked[: prior.n_holes], ranked[prior.n_holes :]
    misses = [
        *misses,
        *(
            HoleNotFound(
                "surplus: less confident than the bar's holes", h.mask_pixels, h.mask_index
            )
            for h in surplus
        ),
    ]
    if not kept:
        return HoleDetections((), tuple(misses), False)

    def pose(h: HoleEstimate) -> Pose:
        return h.T_base_hole if in_base and h.T_base_hole is not None else h.T_camera_hole

    centres = np.array([pose(h).position for h in kept])
    axes = np.array([pose(h).rotation_matrix[:, 2] for h in kept])
    prior_direction = np.asarray(prior.direction, dtype=np.float64)
    if len(kept) >= 2:
        direction = np.linalg.svd(centres - centres.mean(axis=0), full_matrices=False)[2][0]
    else:
        direction = prior_direction.copy()
    if direction @ prior_direction < 0.0:
        direction = -direction
    along = centres @ direction
    order = np.argsort(along)
    steps = np.rint((along[order] - along[order[0]]) / prior.hole_spacing).astype(int)
    consistent = bool(np.all(np.diff(steps) >= 1) and steps[-1] <= prior.n_holes - 1)
    indices = steps if consistent else np.arange(len(kept))
    numbered = consistent and int(steps[-1]) == prior.n_holes - 1
    holes = []
    for index, k in zip(indices, order, strict=True):
        hole = kept[k]
        frame = hole_frame(pose(hole).position, axes[k], direction)
        if in_base and hole.T_base_hole is not None and hole.T_camera_hole is not None:
            T_camera_base = hole.T_camera_hole @ hole.T_base_hole.inverse()
            holes.append(
                replace(
                    hole, T_base_hole=frame, T_camera_hole=T_camera_base @ frame, index=int(index)
                )
            )
        else:
            holes.append(replace(hole, T_camera_hole=frame, index=int(index)))
    if prior.hole_radius is None or not consistent or len(holes) < 2:
        return HoleDetections(tuple(holes), tuple(misses), numbered)
    bar = fit_bar(holes, prior, settings)
    if bar.consistent:
        holes = [fitted.hole for fitted in bar.holes]
    return HoleDetections(tuple(holes), tuple(misses), numbered, bar)
