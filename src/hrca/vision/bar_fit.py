"""The holes of one bar fitted jointly to its known geometry (`BarPrior`: count, spacing,
radius): one centre line, one top face, one radius.

Each hole localised on its own (`hrca.vision.localize`) has its own plane, centre and
radius; a mask too large or shifted by its detector moves its centre one-for-one. The bar's
drawing says more: the holes lie on the bar's centre line `hole_spacing` apart, on one top
face, with one radius. `fit_bar` fits that model to the numbered holes found (two or more):

1. **Model.** Hole i (its index) lies at c_i = o + s_i L d, s_i = i − (n − 1)/2 (n holes,
   L the spacing): o is the bar's origin on the centre line at the middle of the hole row,
   d the unit direction along the bar. The weighted least-squares fit of o and d with the
   spacing held is closed-form: d ∝ Σ w_i (s_i − s̄)(c_i − c̄) (weighted means s̄, c̄),
   o = c̄ − s̄ L d. The normal n is the weighted mean of the holes' axes made orthogonal to
   d (the centres, 60 mm and more apart, fix the line far better than a ring a few
   millimetres wide fixes an axis; so the tilt along the bar comes from the line).
2. **Weights.** w_i = confidence_i · exp(−½ (Δr_i / ``bar_radius_tolerance``)²), Δr_i
   the fitted radius less the bar's (floored at 1e-12).
3. **Radius test.** A hole whose radius is off by more than ``bar_radius_tolerance`` is an
   outlier: the holes of the right radius make the fit. With one such hole left, it
   anchors the fit and the others only give the line's direction (weights × 1e-6); with
   none, the radius cannot tell (a mask bias common to all, or another bar than the prior's)
   and no hole is an outlier by its radius.
4. **Distance test.** Each hole of the fit is compared with the model of the others (of
   two holes: their distance with the spacing's multiple). If one is farther than
   ``bar_distance_tolerance``, it is an outlier when it is the only hole whose removal leaves
   holes that agree. So a hole off the spacing is found; a hole off the line sideways is
   not: three collinear holes cannot tell which end is off (the others' line through either
   pair puts the third off by as much), and the fit then spreads it (an end hole off by δ
   leaves δ/6, δ/3, δ/6 residuals, and errors 5δ/6, δ/3, δ/6).
5. **Consistency.** The holes are consistent (`BarFit.consistent`) when every hole that is
   no outlier lies within ``bar_distance_tolerance`` of the final model.
6. **Result.** Each hole on the model (centre at its offset, z = n, x = d), the outliers'
   too: their position is the model's, predicted from the others. `predict_holes` gives the
   poses of all the bar's holes, the ones not seen included.
7. **Trust** (`locate_hole`, what the task asks): a hole seen that is no outlier is taken
   on the model; an outlier or a hole not seen is predicted from the bar where two holes or
   more agree with it (an outlier that had to inform the fit, with fewer than two holes of
   the right radius, only gives the line's direction and is not trusted); nothing is trusted
   from an inconsistent fit (`UntrustedHoleError`: the robot stops and holds).

`hrca.vision.localize.number_holes` calls `fit_bar` when the prior gives the hole radius and
the holes were numbered consistently; a consistent fit replaces the holes' poses by the
model's, an inconsistent one leaves them as they were (and says why).

Frames: the fit is done in the camera's optical frame (it is rigid, so any frame gives the
same fit) and moved to the base frame with the holes' extrinsics. The bar frame: origin on
the centre line at the middle of the hole row on the top face, x along the bar towards
higher indices, z out of the top face. Units: m.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from hrca.errors import InvalidInputError, UntrustedHoleError
from hrca.geometry import Pose, quat_from_matrix
from hrca.vision.detections import (
    BarFit,
    BarPrior,
    FittedHole,
    HoleDetections,
    HoleEstimate,
    LocalizeSettings,
)


@dataclass(frozen=True)
class _Model:
    """Origin (3,), direction (3,) and normal (3,) of a fitted bar in the camera frame."""

    origin: NDArray
    direction: NDArray
    normal: NDArray


def predict_holes(T_frame_bar: Pose, prior: BarPrior) -> tuple[Pose, ...]:
    """Poses of all the bar's holes from the bar's pose.

    Parameters
    ----------
    T_frame_bar : Pose
        The bar frame (`BarFit.T_camera_bar` or `BarFit.T_base_bar`) in some frame.
    prior : BarPrior
        The bar's hole count and spacing.

    Returns
    -------
    tuple of Pose
        T_frame_hole of holes 0 … n_holes − 1: origin at the opening's centre on the top
        face, z out of the bar, x along the bar.
    """
    offsets = (np.arange(prior.n_holes) - (prior.n_holes - 1) / 2) * prior.hole_spacing
    return tuple(T_frame_bar @ Pose([x, 0.0, 0.0]) for x in offsets)


def locate_hole(
    detections: HoleDetections, index: int, min_confidence: float = 0.0
) -> tuple[Pose, str]:
    """Where hole `index` is, base frame, as far as the detections can be trusted for it.

    Without a joint fit (`HoleDetections.bar` None) a hole seen (with T_base_hole and at
    least `min_confidence`) is where it was seen. With one:

    - an inconsistent fit: no hole is trusted (the holes disagree with the bar's geometry and
      the culprit is unknown);
    - a hole seen that is no outlier: its pose on the model;
    - an outlier, a hole not seen, or one seen below `min_confidence`: predicted from the
      bar, where two holes or more agree with it (an unseen hole only where the numbering is
      certain, `HoleDetections.numbered`).

    Parameters
    ----------
    detections : HoleDetections
        The holes of one frame, in the base frame.
    index : int
        The hole wanted.
    min_confidence : float
        Holes seen less confidently count as not seen.

    Returns
    -------
    T_base_hole : Pose
        The hole's pose.
    how : str
        "seen", or how it was predicted and why (e.g. "predicted from holes 0, 2 and the
        bar's geometry: radius 5.40 mm is +1.15 mm off the bar's 4.25 mm …").

    Raises
    ------
    UntrustedHoleError
        If the hole is not seen and cannot be predicted, or cannot be trusted (see above).
    """
    seen = {
        i: h
        for i, h in detections.by_index().items()
        if h.confidence >= min_confidence and h.T_base_hole is not None
    }
    fit = detections.bar
    if fit is None or fit.T_base_bar is None:
        if index in seen:
            return seen[index].T_base_hole, "seen"
        raise UntrustedHoleError(f"hole {index} is not visible (found: {sorted(seen)})")
    if not fit.consistent:
        raise UntrustedHoleError(
            f"hole {index} cannot be trusted: the holes seen disagree with the bar's geometry "
            f"({fit.reason})"
        )
    fitted = {int(f.hole.index): f for f in fit.holes}
    if index in seen and not fitted[index].outlier:
        return seen[index].T_base_hole, "seen"
    if index in fitted and fitted[index].outlier:
        why = f"hole {index} disagrees with the bar: {fitted[index].reason}"
    elif index in fitted:
        why = f"hole {index} seen with confidence {fitted[index].hole.confidence:.2f}"
    else:
        why = f"hole {index} not seen"
    if len(fit.inliers) < 2:
        raise UntrustedHoleError(
            f"{why}, and fewer than two holes agree with the bar to place it (agree: "
            f"{list(fit.inliers)})"
        )
    if index not in fitted and not detections.numbered:
        raise UntrustedHoleError(f"{why}, and the holes seen could not be numbered")
    if not 0 <= index < fit.prior.n_holes:
        raise UntrustedHoleError(f"the bar has holes 0 … {fit.prior.n_holes - 1}, not {index}")
    return (
        predict_holes(fit.T_base_bar, fit.prior)[index],
        f"predicted from holes {', '.join(map(str, fit.inliers))} and the bar's geometry ({why})",
    )


def fit_bar(
    holes: Sequence[HoleEstimate], prior: BarPrior, settings: LocalizeSettings | None = None
) -> BarFit:
    """Fit the numbered holes of one bar jointly to its geometry (see the module docstring).

    Parameters
    ----------
    holes : sequence of HoleEstimate
        Two or more holes of one frame, numbered (distinct indices in [0, n_holes)), all with
        T_base_hole or all without.
    prior : BarPrior
        The bar's geometry; its hole_radius must be given.
    settings : LocalizeSettings, optional
        The tolerances ``bar_radius_tolerance`` and ``bar_distance_tolerance`` (default:
        `LocalizeSettings()`).

    Returns
    -------
    BarFit
        The bar's pose, each hole on the model with its residuals and outlier flag, the rms
        residual, and whether the holes are consistent with the geometry.

    Raises
    ------
    InvalidInputError
        If the prior has no hole radius, fewer than two holes are given, a hole is not
        numbered, two share an index, an index is outside the bar, some holes have base poses
        and others not, or the centres coincide (no line through them).
    """
    settings = settings or LocalizeSettings()
    holes = _check_holes(holes, prior)
    radius = float(prior.hole_radius)
    centres = np.array([h.centre_camera for h in holes])
    axes = np.array([h.axis_camera for h in holes])
    steps = np.array([h.index for h in holes]) - (prior.n_holes - 1) / 2
    radius_errors = np.array([h.radius for h in holes]) - radius
    weights = np.maximum(
        np.array([h.confidence for h in holes])
        * np.exp(-0.5 * (radius_errors / settings.bar_radius_tolerance) ** 2),
        1e-12,
    )
    by_radius = np.abs(radius_errors) > settings.bar_radius_tolerance  # outliers by radius
    everyone = np.ones(len(holes), bool)
    if np.count_nonzero(~by_radius) >= 2:  # the holes of the right radius make the fit
        used, checked = ~by_radius, ~by_radius
    elif np.count_nonzero(~by_radius) == 1:  # it anchors the fit, the others give the line
        weights[by_radius] *= 1e-6
        used, checked = everyone, ~everyone
    else:  # the radius cannot tell (a mask bias common to all, or another bar): all count
        by_radius = ~everyone
        used, checked = everyone.copy(), everyone

    def fit(use: NDArray) -> tuple[_Model, NDArray]:
        """The model of the holes in `use` and every hole's distance from it."""
        model = _fit_model(centres[use], axes[use], steps[use], weights[use], prior.hole_spacing)
        on_model = model.origin + np.outer(steps * prior.hole_spacing, model.direction)
        return model, np.linalg.norm(centres - on_model, axis=1)

    def off_others(use: NDArray) -> NDArray:
        """Each hole in `use`: its distance from the model of the others in `use` (of two
        holes: their distance less the spacing's multiple, in size); NaN for the rest."""
        members = np.flatnonzero(use)
        off = np.full(len(holes), np.nan)
        if len(members) == 2:
            step = abs(steps[members[1]] - steps[members[0]]) * prior.hole_spacing
            off[members] = abs(np.linalg.norm(centres[members[1]] - centres[members[0]]) - step)
            return off
        for j in members:
            others = use.copy()
            others[j] = False
            off[j] = fit(others)[1][j]
        return off

    tolerance = settings.bar_distance_tolerance
    singled_out = None
    if np.count_nonzero(checked) >= 3:
        off = off_others(checked)
        if np.any(off[checked] > tolerance):
            explains = []  # the holes whose removal leaves holes that agree
            for j in np.flatnonzero(checked):
                others = checked.copy()
                others[j] = False
                if np.all(off_others(others)[others] <= tolerance):
                    explains.append(j)
            if len(explains) == 1 and off[explains[0]] > tolerance:
                singled_out = explains[0]
                used[singled_out] = False
    model, residuals = fit(used)
    fitted = used & ~by_radius  # the holes that are no outliers
    consistent = bool(np.all(residuals[fitted] <= tolerance))
    reason = (
        ""
        if consistent
        else "the holes disagree with the bar's geometry and no one hole explains it: "
        + ", ".join(
            f"hole {holes[j].index} {residuals[j] * 1e3:.2f} mm" for j in np.flatnonzero(fitted)
        )
        + f" off the model (tolerance {tolerance * 1e3:.2f} mm)"
    )
    x, z = model.direction, model.normal
    T_camera_bar = Pose(model.origin, quat_from_matrix(np.column_stack((x, np.cross(z, x), z))))
    T_base_camera = (
        None
        if holes[0].T_base_hole is None
        else holes[0].T_base_hole @ holes[0].T_camera_hole.inverse()
    )
    predicted = predict_holes(T_camera_bar, prior)
    fitted_holes = []
    for k, hole in enumerate(holes):
        reasons = []
        if by_radius[k]:
            reasons.append(
                f"radius {hole.radius * 1e3:.2f} mm is {radius_errors[k] * 1e3:+.2f} mm off the "
                f"bar's {radius * 1e3:.2f} mm (tolerance "
                f"{settings.bar_radius_tolerance * 1e3:.2f} mm)"
            )
        if k == singled_out:
            reasons.append(
                f"centre {residuals[k] * 1e3:.2f} mm off the line of the others (tolerance "
                f"{tolerance * 1e3:.2f} mm)"
            )
        T_camera_hole = predicted[hole.index]
        fitted_holes.append(
            FittedHole(
                measured=hole,
                hole=replace(
                    hole,
                    T_camera_hole=T_camera_hole,
                    T_base_hole=None if T_base_camera is None else T_base_camera @ T_camera_hole,
                ),
                residual=float(residuals[k]),
                axis_residual=float(np.arccos(np.clip(axes[k] @ model.normal, -1.0, 1.0))),
                radius_residual=float(radius_errors[k]),
                outlier=bool(reasons),
                reason="; ".join(reasons),
            )
        )
    return BarFit(
        T_camera_bar=T_camera_bar,
        T_base_bar=None if T_base_camera is None else T_base_camera @ T_camera_bar,
        holes=tuple(fitted_holes),
        rms=float(np.sqrt(np.mean(residuals[fitted] ** 2))),
        consistent=consistent,
        prior=prior,
        reason=reason,
    )


def _check_holes(holes: Sequence[HoleEstimate], prior: BarPrior) -> list[HoleEstimate]:
    """The holes sorted by index; InvalidInputError for what `fit_bar` cannot fit."""
    if prior.hole_radius is None:
        raise InvalidInputError("fitting the bar needs its hole radius (BarPrior.hole_radius)")
    holes = list(holes)
    if len(holes) < 2:
        raise InvalidInputError(f"fitting the bar needs at least 2 holes, got {len(holes)}")
    for hole in holes:
        if not isinstance(hole, HoleEstimate):
            raise InvalidInputError(f"holes must be HoleEstimate, got {type(hole).__name__}")
        if hole.index is None or not 0 <= hole.index < prior.n_holes:
            raise InvalidInputError(
                f"every hole must be numbered in [0, {prior.n_holes}), got index {hole.index} "
                f"(mask {hole.mask_index})"
            )
    indices = [h.index for h in holes]
    if len(set(indices)) != len(indices):
        raise InvalidInputError(f"the holes' indices must be distinct, got {sorted(indices)}")
    if len({h.T_base_hole is None for h in holes}) > 1:
        raise InvalidInputError("either all holes or none must have T_base_hole")
    return sorted(holes, key=lambda h: h.index)


def _fit_model(
    centres: NDArray, axes: NDArray, steps: NDArray, weights: NDArray, spacing: float
) -> _Model:
    """Weighted least-squares line at the given spacing, and the normal orthogonal to it.

    centres, axes (N, 3) in the camera frame; steps (N,) offsets in spacings from the
    bar's middle; weights (N,) > 0; spacing [m].
    """
    total = weights.sum()
    centre = weights @ centres / total
    step = weights @ steps / total
    moment = (weights * (steps - step)) @ (centres - centre)
    length = np.linalg.norm(moment)
    if length <= 1e-9 * total:
        raise InvalidInputError("the holes' centres coincide: no line through them")
    direction = moment / length
    normal = weights @ axes
    normal -= (normal @ direction) * direction
    if np.linalg.norm(normal) < 1e-6 * total:
        raise InvalidInputError("the holes' axes lie along the line through them")
    return _Model(centre - step * spacing * direction, direction, normal / np.linalg.norm(normal))
