"""What hole localisation takes and gives: its settings (`LocalizeSettings`), what it may
assume of the bar (`BarPrior`), and its results: one `HoleEstimate` per hole found, one
`HoleNotFound` per mask that gave none, the joint fit of a bar's holes to its geometry
(`BarFit`, one `FittedHole` per hole, from `hrca.vision.bar_fit`), and `HoleDetections`, the
holes of a frame.

Frames: the camera frame is the optical frame (x right, y down, z forward); a hole frame has
its origin at the centre of the opening on the top face, z along the hole axis out of the
bar, x along the bar in the numbering direction (`hrca.vision.localize`). Units: m, px.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.errors import InvalidInputError
from hrca.geometry import Pose


@dataclass(frozen=True)
class LocalizeSettings:
    """Parameters of the 3-D step (`hrca.vision.localize.localize_hole`).

    Parameters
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
    bar_radius_tolerance : float
        Joint fit (`hrca.vision.bar_fit`): a hole whose fitted radius is off the bar's by more
        [m] is an outlier; its weight in the fit is its confidence times
        exp(-½ (radius error / this)²).
    bar_distance_tolerance : float
        Joint fit: the most a hole's centre may lie off the bar's model [m]; farther, it is an
        outlier, or the holes are inconsistent where that hole cannot be singled out.

    Raises
    ------
    InvalidInputError
        If a parameter is out of its range.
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
    bar_radius_tolerance: float = 0.0005
    bar_distance_tolerance: float = 0.001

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
            "bar_radius_tolerance": self.bar_radius_tolerance > 0.0,
            "bar_distance_tolerance": self.bar_distance_tolerance > 0.0,
        }
        for name, ok in checks.items():
            if not ok:
                raise InvalidInputError(
                    f"LocalizeSettings.{name} is out of range: {getattr(self, name)!r}"
                )


@dataclass(frozen=True)
class BarPrior:
    """What numbering and fitting the holes may assume about the bar: its geometry, from the
    part's drawing (`hrca.vision.localize.number_holes`, `hrca.vision.bar_fit`).

    The holes lie on the bar's centre line, `hole_spacing` apart, symmetric about the bar's
    centre.

    Parameters
    ----------
    n_holes : int
        Holes in the bar.
    hole_spacing : float
        Distance between neighbouring holes [m].
    direction : tuple of 3 floats
        Unit vector in the base frame (the camera frame when no extrinsics are given) along
        which the hole indices grow (see `hrca.vision.localize`).
    hole_radius : float or None
        Radius of the holes [m]. Given, the holes found are fitted jointly to the bar
        (`hrca.vision.bar_fit.fit_bar`); None: each hole keeps its own estimate.

    Raises
    ------
    InvalidInputError
        If n_holes < 1, hole_spacing ≤ 0, direction is not a unit vector or hole_radius is
        not positive.
    """

    n_holes: int = 3
    hole_spacing: float = 0.060
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    hole_radius: float | None = None

    def __post_init__(self) -> None:
        if self.n_holes < 1 or not self.hole_spacing > 0.0:
            raise InvalidInputError(
                f"BarPrior needs n_holes ≥ 1 and hole_spacing > 0, got {self.n_holes}, "
                f"{self.hole_spacing}"
            )
        if self.hole_radius is not None and not self.hole_radius > 0.0:
            raise InvalidInputError(
                f"BarPrior.hole_radius must be positive [m] or None, got {self.hole_radius}"
            )
        if not np.isclose(np.linalg.norm(self.direction), 1.0, atol=1e-6):
            raise InvalidInputError(
                f"BarPrior.direction must be a unit vector, got {self.direction}"
            )


@dataclass(frozen=True, eq=False)
class HoleEstimate:
    """One hole found.

    Parameters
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
    """A mask that gave no hole.

    Parameters
    ----------
    reason : str
        Why (e.g. "mask too small (8 px < 12)").
    mask_pixels : int
        Pixels of the mask.
    mask_index : int
        Position of the mask among those given.
    """

    reason: str
    mask_pixels: int
    mask_index: int = 0


@dataclass(frozen=True, eq=False)
class FittedHole:
    """One hole of a joint fit to the bar (`hrca.vision.bar_fit.fit_bar`).

    Parameters
    ----------
    measured : HoleEstimate
        The hole as localised on its own (numbered).
    hole : HoleEstimate
        The same on the bar's model: centre on the fitted centre line at its index's offset,
        z = the bar's top-face normal, x along the bar (radius, confidence and the rest as
        measured).
    residual : float
        Distance of the measured centre from the model's [m].
    axis_residual : float
        Angle between the measured axis and the bar's normal [rad].
    radius_residual : float
        Measured radius less the bar's [m].
    outlier : bool
        The measured pose is not trusted (radius or centre beyond the tolerances): the hole
        did not inform the fit, or only with a small weight where fewer than two holes had the
        right radius; `hole` is the model's.
    reason : str
        Why it is an outlier ("" if it is not).
    """

    measured: HoleEstimate
    hole: HoleEstimate
    residual: float
    axis_residual: float
    radius_residual: float
    outlier: bool
    reason: str = ""


@dataclass(frozen=True, eq=False)
class BarFit:
    """The holes of one bar fitted jointly to its geometry (`hrca.vision.bar_fit.fit_bar`).

    Parameters
    ----------
    T_camera_bar : Pose
        The bar frame in the camera's optical frame: origin on the holes' centre line at the
        middle of the hole row on the top face, x along the bar (towards higher indices), z
        the top face's normal out of the bar.
    T_base_bar : Pose or None
        The same in the base frame (None without extrinsics).
    holes : tuple of FittedHole
        The holes given, sorted by index.
    rms : float
        Rms centre residual of the holes that are no outliers (of all, where all are) [m].
    consistent : bool
        Whether every hole that is no outlier lies within the distance tolerance of the model.
        False: the holes disagree with the geometry and the culprit cannot be singled out
        (e.g. an end hole off the line sideways, with the radius of the others: from three
        collinear holes one cannot tell which end is off); the holes then keep their own
        estimates.
    prior : BarPrior
        The geometry fitted (count, spacing, radius).
    reason : str
        Why the holes are inconsistent, each one's distance from the model of the others
        ("" if they are consistent).
    """

    T_camera_bar: Pose
    T_base_bar: Pose | None
    holes: tuple[FittedHole, ...]
    rms: float
    consistent: bool
    prior: BarPrior
    reason: str = ""

    @property
    def outliers(self) -> tuple[int, ...]:
        """Indices of the holes flagged as outliers."""
        return tuple(int(f.hole.index) for f in self.holes if f.outlier)

    @property
    def inliers(self) -> tuple[int, ...]:
        """Indices of the holes that agree with the bar (no outliers)."""
        return tuple(int(f.hole.index) for f in self.holes if not f.outlier)


@dataclass(frozen=True)
class HoleDetections:
    """The holes of one frame.

    Parameters
    ----------
    holes : tuple of HoleEstimate
        Found holes, sorted by index (on the bar's model where `bar` is a consistent fit).
    misses : tuple of HoleNotFound
        Masks that gave none (and surplus holes beyond the bar's count, least confident).
    numbered : bool
        Whether the indices are certain: all holes found, or the found ones span the bar.
    bar : BarFit or None
        The joint fit of the holes to the bar's geometry (None: no geometry given, fewer than
        two holes, or holes that could not be numbered consistently).
    """

    holes: tuple[HoleEstimate, ...] = ()
    misses: tuple[HoleNotFound, ...] = ()
    numbered: bool = False
    bar: BarFit | None = None

    def by_index(self) -> dict[int, HoleEstimate]:
        """The numbered holes.

        Returns
        -------
        dict
            {index: hole} of the holes whose index is not None.
        """
        return {h.index: h for h in self.holes if h.index is not None}
