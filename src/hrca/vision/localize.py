"""Hole poses from instance masks and aligned depth: plane, rim rays, circle.

For each mask of a hole opening (H, W bool, from the Mask R-CNN or the classical detector),
`localize_hole`

1. deprojects a ring of pixels just outside the mask (``ring_gap_px`` < distance to the mask
   ≤ ``ring_gap_px + ring_width_px``) with their own depth: points on the bar's top face,
   plus outliers (depth holes are skipped; flying pixels at the rim, the hole's wall where
   the mask is too small);
2. fits that face as a plane robustly: the ring is cut into angular sectors, the median
   point of each sector is a robust sample, every triple of sector medians is a plane
   hypothesis, the one with the most points within ``plane_threshold`` wins and is refined
   by least squares on its inliers (deterministic: no random sampling);
3. takes the rim as the cracks between mask and non-mask pixels: the midpoint of every pair
   of 4-neighbours with one pixel in and one out. Mask pixels are pixel *centres* inside the
   opening, so the mask's own boundary pixels lie about half a pixel inside the true rim;
   the crack midpoints do not (their bias is measured in docs/localization.md);
4. casts the rays through those points onto the plane (their own depth is worse: the rim's
   depth is where flying pixels are), and fits a circle in the plane (algebraic fit with
   Taubin's gradient normalisation, then once more without points off by more than three
   robust standard deviations, e.g. where the rim is hidden);
5. reports centre, axis (plane normal, towards the camera, i.e. out of the bar), radius, the
   rms rim residual and a confidence, and moves the pose to the base frame.

`localize_holes` does this for all masks of a frame and numbers the holes along the bar
(`number_holes`).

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

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from hrca.devices import CameraIntrinsics
from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_from_matrix

#: Sectors of the ring around a mask for the plane hypotheses.
_SECTORS = 12


@dataclass(frozen=True)
class LocalizeSettings:
    """Parameters of the 3-D step.

    Attributes
    ----------
    min_mask_pixels : int
        Masks with fewer pixels are not found ("too small").
    ring_gap_px, ring_width_px : float
        The ring of surface pixels: distance to the mask in (gap, gap + width] [px].
    min_ring_points : int
        Fewer ring pixels with valid depth: not found ("no valid depth around the mask").
    plane_threshold : float
        Inlier distance of the plane fit [m] (D435 noise at 0.5 m is σ ≈ 0.75 mm).
    min_inlier_fraction : float
        Fewer ring points on the plane: not found ("no plane around the mask").
    min_radius, max_radius : float
        Plausible hole radii [m]; other fits are not found.
    min_opening_depth : float
        The median valid depth inside the mask must lie this far [m] behind the plane (an
        opening shows its wall or what is below the bar; a dark spot on a surface does not);
        0 turns the check off, and a mask without valid depth inside passes it.
    residual_scale_px : float
        Rim rms residual [px] at which the confidence falls to exp(-1/2) of the plane's
        inlier fraction.
    """

    min_mask_pixels: int = 12
    ring_gap_px: float = 1.5
    ring_width_px: float = 4.0
    min_ring_points: int = 20
    plane_threshold: float = 0.002
    min_inlier_fraction: float = 0.5
    min_radius: float = 0.002
    max_radius: float = 0.008
    min_opening_depth: float = 0.001
    residual_scale_px: float = 1.0

    def __post_init__(self) -> None:
        checks = {
            "min_mask_pixels": self.min_mask_pixels >= 5,
            "ring_gap_px": self.ring_gap_px >= 0.0,
            "ring_width_px": self.ring_width_px >= 1.0,
            "min_ring_points": self.min_ring_points >= 3,
            "plane_threshold": self.plane_threshold > 0.0,
            "min_inlier_fraction": 0.0 < self.min_inlier_fraction <= 1.0,
            "min_radius": self.min_radius > 0.0,
            "max_radius": self.max_radius > self.min_radius,
            "min_opening_depth": self.min_opening_depth >= 0.0,
            "residual_scale_px": self.residual_scale_px > 0.0,
        }
        for name, ok in checks.items():
            if not ok:
                raise InvalidInputError(
                    f"LocalizeSettings.{name} is out of range: {getattr(self, name)!r}"
                )


@dataclass(frozen=True)
class BarPrior:
    """What numbering the holes may assume about the bar.

    Attributes
    ----------
    n_holes : int
        Holes in the bar.
    hole_spacing : float
        Distance between neighbouring holes [m].
    direction : tuple of 3 floats
        Unit vector in the base frame (the camera frame when no extrinsics are given) along
        which the hole indices grow (see the module docstring).
    """

    n_holes: int = 3
    hole_spacing: float = 0.060
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.n_holes < 1 or not self.hole_spacing > 0.0:
            raise InvalidInputError(
                f"BarPrior needs n_holes ≥ 1 and hole_spacing > 0, got {self.n_holes}, "
                f"{self.hole_spacing}"
            )
        if not np.isclose(np.linalg.norm(self.direction), 1.0, atol=1e-6):
            raise InvalidInputError(
                f"BarPrior.direction must be a unit vector, got {self.direction}"
            )


@dataclass(frozen=True, eq=False)
class HoleEstimate:
    """One hole found.

    Attributes
    ----------
    T_camera_hole : Pose
        Hole frame in the camera's optical frame (origin at the opening's centre on the top
        face, z along the axis out of the bar).
    T_base_hole : Pose or None
        The same in the robot base frame (None without extrinsics).
    radius : float
        Radius of the fitted rim [m].
    rms_residual : float
        Rms distance of the rim points from the circle [m], in the plane.
    n_points : int
        Rim points of the circle fit.
    plane_rms : float
        Rms distance of the plane's inliers from it [m].
    plane_inliers : int
        Ring points on the plane.
    confidence : float
        In [0, 1]: the plane's inlier fraction times exp(-½ (rim rms [px] / scale)²).
    mask_pixels : int
        Pixels of the mask.
    mask_index : int
        Position of the mask among those given.
    index : int or None
        The hole's number along the bar (None until numbered).
    """

    T_camera_hole: Pose
    T_base_hole: Pose | None
    radius: float
    rms_residual: float
    n_points: int
    plane_rms: float
    plane_inliers: int
    confidence: float
    mask_pixels: int
    mask_index: int = 0
    index: int | None = None

    @property
    def centre_camera(self) -> NDArray:
        """Centre of the opening (3,) [m] in the camera frame."""
        return self.T_camera_hole.position

    @property
    def axis_camera(self) -> NDArray:
        """Unit hole axis (3,) out of the bar in the camera frame."""
        return self.T_camera_hole.rotation_matrix[:, 2]


@dataclass(frozen=True)
class HoleNotFound:
    """A mask that gave no hole: why, and how many pixels it had."""

    reason: str
    mask_pixels: int
    mask_index: int = 0


@dataclass(frozen=True)
class HoleDetections:
    """The holes of one frame.

    Attributes
    ----------
    holes : tuple of HoleEstimate
        Found holes, sorted by index.
    misses : tuple of HoleNotFound
        Masks that gave none (and surplus holes beyond the bar's count, least confident).
    numbered : bool
        Whether the indices are certain: all holes found, or the found ones span the bar.
    """

    holes: tuple[HoleEstimate, ...] = ()
    misses: tuple[HoleNotFound, ...] = ()
    numbered: bool = False

    def by_index(self) -> dict[int, HoleEstimate]:
        """{index: hole} of the numbered holes."""
        return {h.index: h for h in self.holes if h.index is not None}


@dataclass(frozen=True)
class _Plane:
    normal: NDArray  # (3,) unit, towards the camera
    offset: float  # normal · p = offset for p on the plane [m] (< 0)
    inliers: int
    fraction: float
    rms: float


def check_depth(depth: object, intrinsics: CameraIntrinsics) -> NDArray:
    """Depth (H, W) [m] as float64 after checking it, 0 = invalid.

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
    if not isinstance(mask, np.ndarray) or mask.shape != shape:
        got = mask.shape if isinstance(mask, np.ndarray) else type(mask).__name__
        raise InvalidInputError(f"a mask must be a {shape} array, got {got}")
    if mask.dtype != bool:
        if not (np.issubdtype(mask.dtype, np.integer) and np.all((mask == 0) | (mask == 1))):
            raise InvalidInputError(f"a mask must be bool (or 0/1), got {mask.dtype}")
        mask = mask.astype(bool)
    return mask


def fit_circle_taubin(points: NDArray) -> tuple[NDArray, float]:
    """Algebraic circle fit with Taubin's normalisation.

    Minimises Σ (A (x² + y²) + B x + C y + D)² subject to the mean squared gradient of the
    algebraic distance being 1, which for centred data reduces to the smallest right
    singular vector of [(z - z̄) / (2 √z̄), x, y] with z = x² + y².

    Parameters
    ----------
    points : (N, 2) array
        Points near a circle, N ≥ 3 (any unit).

    Returns
    -------
    centre : (2,) array
    radius : float

    Raises
    ------
    InvalidInputError
        With fewer than 3 points, or points on a line (no finite circle).
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or len(points) < 3:
        raise InvalidInputError(f"a circle fit needs (N ≥ 3, 2) points, got {points.shape}")
    mean = points.mean(axis=0)
    xy = points - mean
    scale = np.sqrt(np.mean(np.sum(xy * xy, axis=1)))
    if scale == 0.0:
        raise InvalidInputError("a circle fit needs distinct points")
    xy = xy / scale
    z = np.sum(xy * xy, axis=1)
    z_mean = z.mean()
    design = np.column_stack(((z - z_mean) / (2.0 * np.sqrt(z_mean)), xy))
    a_scaled, b, c = np.linalg.svd(design, full_matrices=False)[2][-1]
    a = a_scaled / (2.0 * np.sqrt(z_mean))
    if abs(a) < 1e-9:
        raise InvalidInputError("the points lie on a line: no circle")
    d = -a * z_mean
    centre = np.array([-b, -c]) / (2.0 * a)
    radius = np.sqrt(max(b * b + c * c - 4.0 * a * d, 0.0)) / (2.0 * abs(a))
    return mean + scale * centre, float(scale * radius)


def _fit_plane(points: NDArray, angles: NDArray, threshold: float) -> _Plane | None:
    """Robust plane through points (N, 3) seen around a mask at image angles (N,) [rad]."""
    sector = np.floor((angles + np.pi) / (2 * np.pi) * _SECTORS).astype(int) % _SECTORS
    counts = np.bincount(sector, minlength=_SECTORS)
    samples = [np.median(points[sector == k], axis=0) for k in np.flatnonzero(counts >= 3)]
    if len(samples) < 3:
        return None
    triples = np.array(list(itertools.combinations(samples, 3)))  # (T, 3, 3)
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    good = norms > 1e-12
    if not np.any(good):
        return None
    normals = normals[good] / norms[good, None]
    offsets = np.einsum("ij,ij->i", normals, triples[good, 0])
    support = np.count_nonzero(np.abs(points @ normals.T - offsets) < threshold, axis=0)
    normal, offset = normals[np.argmax(support)], offsets[np.argmax(support)]
    for _ in range(2):  # least squares on the inliers, then once more on its own inliers
        inliers = points[np.abs(points @ normal - offset) < threshold]
        if len(inliers) < 3:
            return None
        centroid = inliers.mean(axis=0)
        normal = np.linalg.svd(inliers - centroid, full_matrices=False)[2][-1]
        offset = float(normal @ centroid)
    if offset > 0.0:  # the camera (origin) on the positive side: out of the bar
        normal, offset = -normal, -offset
    residuals = points @ normal - offset
    inside = np.abs(residuals) < threshold
    return _Plane(
        normal=normal,
        offset=offset,
        inliers=int(inside.sum()),
        fraction=float(inside.mean()),
        rms=float(np.sqrt(np.mean(residuals[inside] ** 2))),
    )


def _rim_pixels(mask: NDArray) -> NDArray:
    """Crack midpoints (N, 2) (u, v) [px] between 4-neighbours of which one is in the mask."""
    right = mask[:, 1:] != mask[:, :-1]
    down = mask[1:, :] != mask[:-1, :]
    rows, cols = np.nonzero(right)
    horizontal = np.column_stack((cols + 0.5, rows))
    rows, cols = np.nonzero(down)
    vertical = np.column_stack((cols, rows + 0.5))
    return np.concatenate((horizontal, vertical)).astype(np.float64)


def _frame(centre: NDArray, axis: NDArray, along: NDArray) -> Pose:
    """A pose at centre with z = axis and x = `along` made orthogonal to it."""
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
    plane = _fit_plane(points, angles, settings.plane_threshold)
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
    rays = intrinsics.rays(rim[:, 0], rim[:, 1])
    towards = rays @ plane.normal
    if np.any(towards >= 0.0):
        return miss("the plane around the mask is seen edge-on")
    rim_points = rays * (plane.offset / towards)[:, None]
    helper = [0.0, 1.0, 0.0] if abs(plane.normal[1]) < 0.9 else [1.0, 0.0, 0.0]
    e1 = np.cross(plane.normal, helper)  # any basis (e1, e2) of the plane
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(plane.normal, e1)
    origin = rim_points.mean(axis=0)
    flat = (rim_points - origin) @ np.column_stack((e1, e2))
    try:
        centre, radius = fit_circle_taubin(flat)
        residuals = np.abs(np.linalg.norm(flat - centre, axis=1) - radius)
        keep = residuals <= 3.0 * 1.4826 * np.median(residuals) + 1e-9
        if 3 <= np.count_nonzero(keep) < len(flat):
            centre, radius = fit_circle_taubin(flat[keep])
            residuals = np.abs(np.linalg.norm(flat[keep] - centre, axis=1) - radius)
    except InvalidInputError as error:
        return miss(f"no circle through the rim ({error})")
    if not settings.min_radius <= radius <= settings.max_radius:
        return miss(
            f"radius {radius * 1e3:.2f} mm outside [{settings.min_radius * 1e3:.2f}, "
            f"{settings.max_radius * 1e3:.2f}] mm"
        )
    centre_camera = origin + centre[0] * e1 + centre[1] * e2
    rms = float(np.sqrt(np.mean(residuals**2)))
    pixel_size = centre_camera[2] / intrinsics.fx  # footprint of a pixel there [m]
    confidence = plane.fraction * np.exp(
        -0.5 * (rms / pixel_size / settings.residual_scale_px) ** 2
    )
    T_camera_hole = _frame(centre_camera, plane.normal, np.array([1.0, 0.0, 0.0]))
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
        Hole count, spacing and numbering direction (see `number_holes`).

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
    return number_holes(found, misses, prior or BarPrior(), T_base_camera is not None)


def number_holes(
    found: Sequence[HoleEstimate],
    misses: Sequence[HoleNotFound] = (),
    prior: BarPrior | None = None,
    in_base: bool = True,
) -> HoleDetections:
    """Number holes along the bar (see the module docstring) and turn each hole frame's x
    axis along the bar.

    Keeps the `prior.n_holes` most confident holes (the others become misses). Works in the
    base frame when `in_base` (every hole has T_base_hole), else in the camera frame.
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
        frame = _frame(pose(hole).position, axes[k], direction)
        if in_base and hole.T_base_hole is not None and hole.T_camera_hole is not None:
            T_camera_base = hole.T_camera_hole @ hole.T_base_hole.inverse()
            holes.append(
                replace(
                    hole, T_base_hole=frame, T_camera_hole=T_camera_base @ frame, index=int(index)
                )
            )
        else:
            holes.append(replace(hole, T_camera_hole=frame, index=int(index)))
    return HoleDetections(tuple(holes), tuple(misses), numbered)
