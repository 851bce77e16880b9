"""The joint fit of a bar's holes to its geometry on synthetic hole estimates: exact holes,
noise, a mask too large or shifted, two holes, one hole, a turned and tilted bar, what is
refused, the hook in the numbering, and which holes `locate_hole` trusts or predicts."""

import numpy as np
import pytest

from hrca.errors import InvalidInputError, UntrustedHoleError
from hrca.geometry import Pose, quat_exp
from hrca.sim.scene import BarGeometry
from hrca.vision.bar_fit import fit_bar, locate_hole, predict_holes
from hrca.vision.detections import BarPrior, HoleEstimate, LocalizeSettings
from hrca.vision.localize import number_holes

MM = 1e-3
BAR = BarGeometry()
PRIOR = BarPrior(BAR.n_holes, BAR.hole_spacing, hole_radius=BAR.hole_radius)
#: The optical frame above the bar, looking down at it at a slant (as in the twin).
T_BASE_CAMERA = Pose([0.5, -0.26, 0.46], quat_exp([0.5 * (np.pi - 0.65), 0.0, 0.0]))


def bar_pose(yaw_deg=0.0, tilt_deg=0.0):
    """T_base_bar of a bar at (0.5, 0.02, 0.12) m turned about z, then tilted about its x."""
    turn = quat_exp([0.0, 0.0, np.radians(yaw_deg) / 2])
    tilt = quat_exp([np.radians(tilt_deg) / 2, 0.0, 0.0])
    return Pose([0.5, 0.02, 0.12], turn) @ Pose(np.zeros(3), tilt)


def estimate(T_base_hole, index, radius=BAR.hole_radius, confidence=0.9):
    """A numbered hole estimate at T_base_hole, seen by the camera at T_BASE_CAMERA."""
    return HoleEstimate(
        T_camera_hole=T_BASE_CAMERA.inverse() @ T_base_hole,
        T_base_hole=T_base_hole,
        radius=radius,
        rms_residual=1e-4,
        n_points=40,
        plane_rms=1e-4,
        plane_inliers=100,
        confidence=confidence,
        mask_pixels=100,
        mask_index=index,
        index=index,
    )


def perturbed(T_base_hole, rng, centre_sigma, axis_sigma_deg):
    """T_base_hole with its centre moved by N(0, centre_sigma²) per axis [m] and its axis
    turned by N(0, axis_sigma²) about two axes across it."""
    turn = np.radians(axis_sigma_deg) * np.array([*rng.normal(size=2), 0.0])
    moved = Pose(T_base_hole.position + rng.normal(0.0, centre_sigma, 3), T_base_hole.quaternion)
    return moved @ Pose(np.zeros(3), quat_exp(turn / 2))


def centre_error(T_base_hole, truth):
    return np.linalg.norm(T_base_hole.position - truth.position)


def axis_error_deg(T_base_hole, truth):
    z, z_true = T_base_hole.rotation_matrix[:, 2], truth.rotation_matrix[:, 2]
    return np.degrees(np.arccos(np.clip(z @ z_true, -1.0, 1.0)))


@pytest.mark.parametrize(("yaw_deg", "tilt_deg"), [(0.0, 0.0), (20.0, 10.0), (-20.0, -10.0)])
def test_exact_holes_give_the_bar_exactly_and_predict_its_holes(yaw_deg, tilt_deg):
    T_base_bar = bar_pose(yaw_deg, tilt_deg)
    truth = predict_holes(T_base_bar, PRIOR)
    fit = fit_bar([estimate(T, i) for i, T in enumerate(truth)][::-1], PRIOR)
    assert fit.consistent
    assert fit.reason == ""
    assert fit.outliers == ()
    assert fit.T_base_bar.distance(T_base_bar) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert (T_BASE_CAMERA @ fit.T_camera_bar).distance(T_base_bar) == pytest.approx(
        (0.0, 0.0), abs=1e-12
    )
    assert fit.rms == pytest.approx(0.0, abs=1e-12)
    assert [f.hole.index for f in fit.holes] == [0, 1, 2]
    for fitted, T in zip(fit.holes, truth, strict=True):
        assert fitted.hole.T_base_hole.distance(T) == pytest.approx((0.0, 0.0), abs=1e-12)
        assert (fitted.residual, fitted.axis_residual) == pytest.approx((0.0, 0.0), abs=1e-9)
        assert not fitted.outlier
    # the scene's own hole poses are the prediction's
    scene_holes = [T_base_bar @ Pose([x, 0.0, 0.0]) for x in BAR.hole_offsets()]
    for predicted, T in zip(predict_holes(fit.T_base_bar, PRIOR), scene_holes, strict=True):
        assert predicted.distance(T) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_noise_shrinks_the_centre_and_axis_errors_below_the_per_hole_ones(rng):
    per_hole, joint, per_axis, joint_axis = [], [], [], []
    for _ in range(200):
        T_base_bar = bar_pose(rng.uniform(-20.0, 20.0), rng.uniform(-10.0, 10.0))
        truth = predict_holes(T_base_bar, PRIOR)
        holes = [
            estimate(perturbed(T, rng, 0.1 * MM, 0.5), i, BAR.hole_radius + rng.normal(0, 5e-5))
            for i, T in enumerate(truth)
        ]
        fit = fit_bar(holes, PRIOR)
        assert fit.consistent
        assert fit.outliers == ()
        for hole, fitted, T in zip(holes, fit.holes, truth, strict=True):
            per_hole.append(centre_error(hole.T_base_hole, T))
            joint.append(centre_error(fitted.hole.T_base_hole, T))
            per_axis.append(axis_error_deg(hole.T_base_hole, T))
            joint_axis.append(axis_error_deg(fitted.hole.T_base_hole, T))
    # 5 parameters from 9 coordinates: rms centre error √(5/9) of the per-hole one (0.75)
    assert np.sqrt(np.mean(np.square(joint))) < 0.8 * np.sqrt(np.mean(np.square(per_hole)))
    # the normal: a mean of three axes, its tilt along the bar from the line
    assert np.median(joint_axis) < 0.6 * np.median(per_axis)
    # the stated tolerances, 600 holes at 0.1 mm per axis and 0.5° per axis (measured: max
    # 0.30 mm and 0.84°, per hole 0.36 mm and 1.75°)
    assert max(joint) < 0.4 * MM
    assert max(joint_axis) < 1.2


@pytest.mark.parametrize("index", [0, 1, 2])
def test_a_mask_too_large_is_flagged_and_its_hole_put_back_on_the_bar(rng, index):
    """As in the twin's one failure: radius 5.4 mm for 4.25, the centre 2 mm off sideways."""
    T_base_bar = bar_pose(12.0, 5.0)
    truth = predict_holes(T_base_bar, PRIOR)
    holes = [estimate(perturbed(T, rng, 0.05 * MM, 0.3), i) for i, T in enumerate(truth)]
    sideways = T_base_bar.rotation_matrix[:, 1]
    bad = Pose(truth[index].position + 2 * MM * sideways, truth[index].quaternion)
    holes[index] = estimate(bad, index, radius=5.4 * MM, confidence=0.6)
    fit = fit_bar(holes, PRIOR)
    assert fit.consistent
    assert fit.outliers == (index,)
    assert "radius 5.40 mm" in fit.holes[index].reason
    assert fit.holes[index].radius_residual == pytest.approx(1.15 * MM, abs=1e-9)
    assert fit.holes[index].residual == pytest.approx(2 * MM, abs=0.3 * MM)
    assert centre_error(fit.holes[index].hole.T_base_hole, truth[index]) < 0.3 * MM
    assert centre_error(holes[index].T_base_hole, truth[index]) > 1.9 * MM  # before


def test_a_hole_off_the_spacing_is_singled_out_by_its_distance(rng):
    T_base_bar = bar_pose(-8.0)
    truth = predict_holes(T_base_bar, PRIOR)
    holes = [estimate(perturbed(T, rng, 0.05 * MM, 0.3), i) for i, T in enumerate(truth)]
    along = T_base_bar.rotation_matrix[:, 0]
    holes[2] = estimate(Pose(truth[2].position + 2 * MM * along, truth[2].quaternion), 2)
    fit = fit_bar(holes, PRIOR)
    assert fit.consistent
    assert fit.outliers == (2,)
    assert "off the line of the others" in fit.holes[2].reason
    assert centre_error(fit.holes[2].hole.T_base_hole, truth[2]) < 0.3 * MM


def test_a_hole_off_the_line_sideways_with_the_right_radius_is_spread_or_reported():
    """Three collinear holes cannot tell which end is off the line sideways: no hole is
    flagged; within the tolerance the fit spreads the error (never beyond the largest
    per-hole one), beyond it the fit says so and the numbering keeps the holes' own poses."""
    T_base_bar = bar_pose(5.0)
    truth = predict_holes(T_base_bar, PRIOR)
    sideways = T_base_bar.rotation_matrix[:, 1]
    holes = [estimate(T, i) for i, T in enumerate(truth)]
    holes[0] = estimate(Pose(truth[0].position + 2 * MM * sideways, truth[0].quaternion), 0)
    fit = fit_bar(holes, PRIOR)
    assert fit.consistent
    assert fit.outliers == ()
    errors = [centre_error(f.hole.T_base_hole, T) for f, T in zip(fit.holes, truth, strict=True)]
    # the linear least-squares split (to second order in 2 mm / 60 mm)
    thirds = np.array([5.0, 2.0, 1.0]) / 3 * MM
    np.testing.assert_allclose(errors, thirds, atol=1e-6)
    residuals = [f.residual for f in fit.holes]
    np.testing.assert_allclose(residuals, [thirds[2], thirds[1], thirds[2]], atol=1e-6)
    holes[0] = estimate(Pose(truth[0].position + 4 * MM * sideways, truth[0].quaternion), 0)
    fit = fit_bar(holes, PRIOR)
    assert not fit.consistent
    assert fit.outliers == ()
    assert "hole 1 1.33 mm" in fit.reason
    detections = number_holes([replace_index(h) for h in holes], prior=PRIOR)
    assert detections.bar is not None
    assert not detections.bar.consistent
    for hole, given in zip(detections.holes, holes, strict=True):
        np.testing.assert_allclose(hole.T_base_hole.position, given.T_base_hole.position, atol=0)


def same_pose(a, b):
    """The same computation gave both: equal to the bit."""
    np.testing.assert_array_equal(a.as_array(), b.as_array())


def replace_index(hole):
    """The hole as found, before numbering."""
    return HoleEstimate(**{**hole.__dict__, "index": None})


def test_two_holes_fix_the_bar_and_predict_the_third(rng):
    T_base_bar = bar_pose(15.0, 8.0)
    truth = predict_holes(T_base_bar, PRIOR)
    for pair in ((0, 1), (1, 2), (0, 2)):
        fit = fit_bar([estimate(truth[i], i) for i in pair], PRIOR)
        assert fit.consistent
        assert fit.outliers == ()
        assert fit.T_base_bar.distance(T_base_bar) == pytest.approx((0.0, 0.0), abs=1e-12)
    # one of two with a mask too large: it only moves along the line to the spacing
    along = T_base_bar.rotation_matrix[:, 0]
    bad = estimate(Pose(truth[1].position + 1.5 * MM * along, truth[1].quaternion), 1, 5.3 * MM)
    fit = fit_bar([estimate(truth[0], 0), bad], PRIOR)
    assert fit.consistent
    assert fit.outliers == (1,)
    assert centre_error(fit.holes[1].hole.T_base_hole, truth[1]) < 0.1 * MM
    assert centre_error(fit.holes[0].hole.T_base_hole, truth[0]) < 0.1 * MM
    # two holes off the spacing by twice the tolerance: each is off the model by it
    far = estimate(Pose(truth[1].position + 2.5 * MM * along, truth[1].quaternion), 1)
    fit = fit_bar([estimate(truth[0], 0), far], PRIOR)
    assert not fit.consistent
    assert "hole 0 1.25 mm, hole 1 1.25 mm" in fit.reason


def test_one_hole_is_left_as_it_is_and_no_geometry_leaves_the_numbering_as_it_was(rng):
    T_base_bar = bar_pose(10.0)
    truth = predict_holes(T_base_bar, PRIOR)
    holes = [estimate(perturbed(T, rng, 0.1 * MM, 1.0), i) for i, T in enumerate(truth)]
    holes = [replace_index(h) for h in holes]
    alone = number_holes(holes[:1], prior=PRIOR)
    assert alone.bar is None
    plain = number_holes(holes[:1])
    same_pose(alone.holes[0].T_base_hole, plain.holes[0].T_base_hole)
    without = number_holes(holes, prior=BarPrior())
    assert without.bar is None
    joint = number_holes(holes, prior=PRIOR)
    assert joint.bar is not None
    assert joint.bar.consistent
    for hole, fitted in zip(joint.holes, joint.bar.holes, strict=True):
        assert hole is fitted.hole
    for hole, before in zip(without.holes, (f.measured for f in joint.bar.holes), strict=True):
        same_pose(hole.T_base_hole, before.T_base_hole)


def test_holes_seen_from_the_camera_alone_are_fitted_in_its_frame():
    truth = predict_holes(bar_pose(-15.0, 6.0), PRIOR)
    holes = [estimate(T, i) for i, T in enumerate(truth)]
    alone = [HoleEstimate(**{**h.__dict__, "T_base_hole": None}) for h in holes]
    fit = fit_bar(alone, PRIOR)
    assert fit.T_base_bar is None
    assert all(f.hole.T_base_hole is None for f in fit.holes)
    for fitted, hole in zip(fit.holes, holes, strict=True):
        assert fitted.hole.T_camera_hole.distance(hole.T_camera_hole) == pytest.approx(
            (0.0, 0.0), abs=1e-12
        )


def test_degenerate_input_is_a_clear_error():
    truth = predict_holes(bar_pose(), PRIOR)
    holes = [estimate(T, i) for i, T in enumerate(truth)]
    with pytest.raises(InvalidInputError, match="hole radius"):
        fit_bar(holes, BarPrior())
    with pytest.raises(InvalidInputError, match="at least 2 holes, got 1"):
        fit_bar(holes[:1], PRIOR)
    with pytest.raises(InvalidInputError, match="numbered"):
        fit_bar([holes[0], replace_index(holes[1])], PRIOR)
    with pytest.raises(InvalidInputError, match=r"numbered in \[0, 3\), got index 3"):
        fit_bar([holes[0], estimate(truth[1], 3)], PRIOR)
    with pytest.raises(InvalidInputError, match="distinct"):
        fit_bar([holes[0], estimate(truth[1], 0)], PRIOR)
    with pytest.raises(InvalidInputError, match="T_base_hole"):
        fit_bar([holes[0], HoleEstimate(**{**holes[1].__dict__, "T_base_hole": None})], PRIOR)
    with pytest.raises(InvalidInputError, match="coincide"):
        fit_bar([holes[0], estimate(truth[0], 1)], PRIOR)
    with pytest.raises(InvalidInputError, match="HoleEstimate"):
        fit_bar([holes[0], truth[1]], PRIOR)
    with pytest.raises(InvalidInputError, match="hole_radius"):
        BarPrior(hole_radius=0.0)
    with pytest.raises(InvalidInputError, match="bar_distance_tolerance"):
        LocalizeSettings(bar_distance_tolerance=0.0)


def detected(holes):
    """The holes, numbered and fitted jointly as the cell's detectors do."""
    return number_holes([replace_index(h) for h in holes], prior=PRIOR)


def test_locate_hole_takes_a_trusted_hole_on_the_model_and_predicts_a_flagged_one(rng):
    """A mask too large on hole 1 (as in the twin's one failure): holes 0 and 2 are taken as
    seen, on the model; hole 1 is predicted from them within 0.3 mm (2 mm off before)."""
    T_base_bar = bar_pose(-12.0, 4.0)
    truth = predict_holes(T_base_bar, PRIOR)
    holes = [estimate(perturbed(T, rng, 0.05 * MM, 0.3), i) for i, T in enumerate(truth)]
    sideways = T_base_bar.rotation_matrix[:, 1]
    bad = Pose(truth[1].position + 2 * MM * sideways, truth[1].quaternion)
    holes[1] = estimate(bad, 1, radius=5.4 * MM, confidence=0.6)
    detections = detected(holes)
    assert detections.bar.outliers == (1,)
    assert detections.bar.inliers == (0, 2)
    for index in (0, 2):
        pose, how = locate_hole(detections, index)
        assert how == "seen"
        same_pose(pose, detections.by_index()[index].T_base_hole)
    pose, how = locate_hole(detections, 1)
    assert how.startswith("predicted from holes 0, 2 and the bar's geometry (hole 1 disagrees")
    assert "radius 5.40 mm" in how
    assert centre_error(pose, truth[1]) < 0.3 * MM
    assert axis_error_deg(pose, truth[1]) < 1.0
    same_pose(pose, detections.by_index()[1].T_base_hole)  # the numbering's hole is the same


def test_an_unseen_hole_is_predicted_from_the_bar_where_the_numbering_is_certain(rng):
    """Holes 0 and 2 seen (they span the bar: numbered): hole 1 predicted within 0.3 mm and
    1.5° under 0.1 mm / 0.5° noise; holes 0 and 1 seen could be 1 and 2: refused. A hole seen
    less confidently than asked for is predicted from the bar too."""
    for _ in range(20):
        T_base_bar = bar_pose(rng.uniform(-20.0, 20.0), rng.uniform(-8.0, 8.0))
        truth = predict_holes(T_base_bar, PRIOR)
        holes = [estimate(perturbed(T, rng, 0.1 * MM, 0.5), i) for i, T in enumerate(truth)]
        detections = detected([holes[0], holes[2]])
        assert detections.numbered
        pose, how = locate_hole(detections, 1)
        assert how == "predicted from holes 0, 2 and the bar's geometry (hole 1 not seen)"
        assert centre_error(pose, truth[1]) < 0.3 * MM
        assert axis_error_deg(pose, truth[1]) < 1.5
    ambiguous = detected(holes[:2])
    assert not ambiguous.numbered
    assert ambiguous.bar is not None
    with pytest.raises(UntrustedHoleError, match="hole 2 not seen, and the holes seen could not"):
        locate_hole(ambiguous, 2)
    faint = detected([holes[0], estimate(truth[1], 1, confidence=0.1), holes[2]])
    pose, how = locate_hole(faint, 1, min_confidence=0.2)
    assert how.endswith("(hole 1 seen with confidence 0.10)")
    assert centre_error(pose, truth[1]) < 0.3 * MM
    assert locate_hole(faint, 1)[1] == "seen"


def test_locate_hole_refuses_what_it_cannot_trust():
    """An inconsistent fit (an end hole 4 mm off the line sideways): no hole; an outlier that
    had to inform the fit (the other of two holes has the right radius): not it, the other
    yes; without a joint fit: the holes seen, and nothing else."""
    T_base_bar = bar_pose(5.0)
    truth = predict_holes(T_base_bar, PRIOR)
    sideways = T_base_bar.rotation_matrix[:, 1]
    holes = [estimate(T, i) for i, T in enumerate(truth)]
    holes[0] = estimate(Pose(truth[0].position + 4 * MM * sideways, truth[0].quaternion), 0)
    inconsistent = detected(holes)
    assert not inconsistent.bar.consistent
    for index in (0, 1, 2):
        with pytest.raises(UntrustedHoleError, match="disagree with the bar's geometry"):
            locate_hole(inconsistent, index)
    bad = estimate(Pose(truth[2].position + 2 * MM * sideways, truth[2].quaternion), 2, 5.4 * MM)
    pair = detected([estimate(truth[0], 0), bad])
    assert pair.bar.consistent
    assert pair.bar.outliers == (2,)
    with pytest.raises(UntrustedHoleError, match=r"fewer than two holes agree .*\(agree: \[0\]\)"):
        locate_hole(pair, 2)
    with pytest.raises(UntrustedHoleError, match="hole 1 not seen, and fewer than two"):
        locate_hole(pair, 1)
    assert locate_hole(pair, 0)[1] == "seen"
    plain = number_holes([replace_index(holes[0]), replace_index(holes[2])])
    assert plain.bar is None
    assert plain.numbered
    same_pose(locate_hole(plain, 2)[0], plain.by_index()[2].T_base_hole)
    with pytest.raises(UntrustedHoleError, match=r"hole 1 is not visible \(found: \[0, 2\]\)"):
        locate_hole(plain, 1)


def test_holes_off_the_spacings_are_not_numbered_and_not_fitted():
    """Two holes 30 mm apart are no two holes of the bar: no fit (`HoleDetections.bar` None),
    each hole as it was."""
    T_base_bar = bar_pose(10.0)
    truth = predict_holes(T_base_bar, PRIOR)
    along = T_base_bar.rotation_matrix[:, 0]
    half = Pose(truth[0].position + 30 * MM * along, truth[0].quaternion)
    detections = detected([estimate(truth[0], 0), estimate(half, 1)])
    assert detections.bar is None
    assert not detections.numbered
    found = sorted(tuple(h.T_base_hole.position) for h in detections.holes)
    expected = sorted(tuple(T.position) for T in (truth[0], half))
    np.testing.assert_allclose(found, expected, atol=1e-15)
