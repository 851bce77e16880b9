"""Mask + depth → hole pose: the circle fit, synthetic openings under the D435 noise model,
rendered frames of the twin with ground-truth masks, numbering, and what is refused."""

import numpy as np
import pytest
from scipy import ndimage

from hrca.devices import CameraIntrinsics
from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_exp
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.depth_noise import D435_NOISE
from hrca.sim.scene import BarGeometry, PlacementRanges
from hrca.vision.detections import BarPrior, HoleEstimate, HoleNotFound, LocalizeSettings
from hrca.vision.fitting import fit_circle_taubin
from hrca.vision.localize import localize_hole, localize_holes, number_holes

MM = 1e-3
K = CameraIntrinsics(640, 480, 615.0, 615.0, 319.5, 239.5)
RADIUS = BarGeometry().hole_radius


def opening(rng, distance=0.5, tilt_deg=37.0, radius=RADIUS, blind=0.01):
    """A plane `distance` [m] away whose normal is turned `tilt_deg` from the view axis, with
    a circular opening (a blind hole `blind` deep) near the image centre: the true centre
    (3,), axis (3,), the mask (pixel centres inside the opening) and perfect depth."""
    tilt = np.radians(tilt_deg)
    axis = np.array([0.0, -np.sin(tilt), -np.cos(tilt)])
    axis = Pose(np.zeros(3), quat_exp([0, 0, rng.uniform(-np.pi, np.pi) / 2])).transform(axis)
    centre = np.array([*rng.uniform(-0.03, 0.03, 2), distance])
    v, u = np.mgrid[0 : K.height, 0 : K.width]
    rays = np.stack(((u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones(u.shape)), axis=-1)
    t = (axis @ centre) / (rays @ axis)
    inside = np.linalg.norm(rays * t[..., None] - centre, axis=-1) < radius
    t_bottom = (axis @ centre - blind) / (rays @ axis)
    depth = np.where(inside, t_bottom, t).astype(np.float32)
    return centre, axis, inside, depth


def test_taubin_fit_is_exact_on_a_circle_and_refuses_a_line(rng):
    angles = rng.uniform(0.0, np.pi, 20)  # half a circle is enough
    points = np.array([0.3, -0.2]) + 0.004 * np.column_stack((np.cos(angles), np.sin(angles)))
    centre, radius = fit_circle_taubin(points)
    np.testing.assert_allclose(centre, [0.3, -0.2], atol=1e-12)
    assert radius == pytest.approx(0.004, abs=1e-12)
    with pytest.raises(InvalidInputError, match="line"):
        fit_circle_taubin(np.column_stack((np.arange(5.0), 2 * np.arange(5.0))))
    with pytest.raises(InvalidInputError, match="N ≥ 3"):
        fit_circle_taubin(points[:2])


def test_centre_within_half_a_millimetre_at_half_a_metre_under_the_noise_model(rng):
    errors, radii, axes = [], [], []
    for _ in range(12):
        centre, axis, mask, depth = opening(rng, tilt_deg=rng.uniform(0.0, 50.0))
        noisy = D435_NOISE.apply(depth, K, rng)
        hole = localize_hole(mask, noisy, K)
        assert isinstance(hole, HoleEstimate), hole
        errors.append(np.linalg.norm(hole.centre_camera - centre))
        radii.append(hole.radius - RADIUS)
        axes.append(np.arccos(np.clip(hole.axis_camera @ axis, -1.0, 1.0)))
        assert hole.T_base_hole is None
        assert 0.5 < hole.confidence <= 1.0
    assert max(errors) < 0.5 * MM
    assert np.median(errors) < 0.2 * MM
    assert np.max(np.abs(radii)) < 0.3 * MM
    assert np.degrees(np.max(axes)) < 2.0


def test_rim_is_the_crack_between_mask_and_background_so_the_radius_is_unbiased(rng):
    """Mask pixels are centres inside the opening: taking the cracks beside them (not the
    pixels) leaves no radius bias; the pixel centres would shrink it by ≈ half a pixel."""
    biases = []
    for _ in range(8):
        _, _, mask, depth = opening(rng)
        hole = localize_hole(mask, depth, K)
        biases.append(hole.radius - RADIUS)
    pixel = 0.5 / K.fx  # footprint of a pixel at 0.5 m [m]
    assert abs(np.mean(biases)) < 0.1 * pixel
    assert pixel / 2 > 0.3 * MM  # what the half-pixel bias would have been


def test_flying_pixels_and_depth_holes_around_the_rim_are_ignored(rng):
    centre, _, mask, depth = opening(rng)
    ring = (ndimage.distance_transform_edt(~mask) <= 6.0) & ~mask
    rows, cols = np.nonzero(ring)
    picks = rng.permutation(len(rows))
    flying, holes = picks[: len(rows) // 5], picks[len(rows) // 5 : len(rows) // 2]
    corrupt = D435_NOISE.apply(depth, K, rng)
    corrupt[rows[flying], cols[flying]] += rng.uniform(0.003, 0.02, len(flying))
    corrupt[rows[holes], cols[holes]] = 0.0
    hole = localize_hole(mask, corrupt, K)
    assert np.linalg.norm(hole.centre_camera - centre) < 0.5 * MM
    assert hole.plane_rms < 1 * MM  # the flying pixels (≥ 3 mm off) are outliers


def test_masks_that_show_no_hole_are_not_found_with_a_reason():
    _, _, mask, depth = opening(np.random.default_rng(3))
    small = np.zeros_like(mask)
    small[240, 320:325] = True
    result = localize_hole(small, depth, K, mask_index=4)
    assert isinstance(result, HoleNotFound)
    assert "too small" in result.reason
    assert (result.mask_pixels, result.mask_index) == (5, 4)
    assert "no valid depth" in localize_hole(mask, np.zeros_like(depth), K).reason
    flat = opening(np.random.default_rng(3), blind=0.0)[3]  # a spot on the surface
    assert "no opening" in localize_hole(mask, flat, K).reason
    _, _, big, deep = opening(np.random.default_rng(3), radius=3 * RADIUS)
    assert "radius" in localize_hole(big, deep, K).reason


def test_a_mask_at_the_image_border_is_handled(rng):
    """The ring around a mask at the border has empty sectors (and its rim there is the
    border's, not the hole's): an answer either way, never a warning or an exception."""
    _, _, mask, depth = opening(rng)
    shift = -int(np.flatnonzero(mask.any(axis=0)).mean())  # the opening's centre to column 0
    cut = np.roll(mask, shift, axis=1)
    cut[:, shift:] = False
    result = localize_hole(cut, depth, K)
    assert isinstance(result, HoleEstimate | HoleNotFound)
    assert result.mask_pixels == np.count_nonzero(cut)


@pytest.mark.parametrize(
    ("depth", "match"),
    [
        (np.full((480, 640), np.nan, dtype=np.float32), "NaN"),
        (np.zeros((480, 641), dtype=np.float32), "shape"),
        (np.zeros((480, 640), dtype=np.uint16), "floating point"),
        (np.full((480, 640), -0.1), "negative"),
        ([[0.5] * 640] * 480, "numpy array"),
    ],
)
def test_corrupt_depth_is_a_clear_error(depth, match):
    mask = np.zeros((480, 640), dtype=bool)
    with pytest.raises(InvalidInputError, match=match):
        localize_holes([mask], depth, K)
    with pytest.raises(InvalidInputError, match=match):
        localize_hole(mask, depth, K)


def test_malformed_masks_and_settings_are_refused():
    depth = np.zeros((480, 640), dtype=np.float32)
    with pytest.raises(InvalidInputError, match="mask"):
        localize_holes([np.zeros((48, 64), dtype=bool)], depth, K)
    with pytest.raises(InvalidInputError, match="bool"):
        localize_holes([np.full((480, 640), 0.5)], depth, K)
    with pytest.raises(InvalidInputError, match="max_radius"):
        LocalizeSettings(min_radius=0.01, max_radius=0.005)
    with pytest.raises(InvalidInputError, match="unit vector"):
        BarPrior(direction=(1.0, 1.0, 0.0))


def _estimate(position, confidence=0.9, mask_index=0):
    T = Pose(position, [0.0, 1.0, 0.0, 0.0])  # any orientation: z is the axis
    return HoleEstimate(T, T, RADIUS, 1e-4, 40, 1e-4, 100, confidence, 100, mask_index)


def test_holes_are_numbered_along_the_bar_in_the_prior_direction(rng):
    yaw = np.radians(15.0)
    along = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    centres = [np.array([0.5, 0.0, 0.12]) + (k - 1) * 0.06 * along for k in range(3)]
    shuffled = [_estimate(centres[k], mask_index=k) for k in (2, 0, 1)]
    detections = number_holes(shuffled)
    assert detections.numbered
    assert [h.index for h in detections.holes] == [0, 1, 2]
    for k, hole in enumerate(detections.holes):
        np.testing.assert_allclose(hole.T_base_hole.position, centres[k])
        R = hole.T_base_hole.rotation_matrix
        np.testing.assert_allclose(R[:, 0], along, atol=1e-9)  # x along the bar
        np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-9)  # z kept
    flipped = number_holes(shuffled, prior=BarPrior(direction=(-1.0, 0.0, 0.0)))
    assert [h.mask_index for h in flipped.holes] == [2, 1, 0]
    ends = number_holes([_estimate(centres[2]), _estimate(centres[0])])
    assert ends.numbered  # 120 mm apart: the middle one is missing
    assert [h.index for h in ends.holes] == [0, 2]
    neighbours = number_holes([_estimate(centres[1]), _estimate(centres[2])])
    assert not neighbours.numbered  # 1 and 2, or 0 and 1: the image cannot tell
    extra = _estimate(centres[1] + [0.0, 0.02, 0.0], confidence=0.1, mask_index=7)
    four = number_holes([*shuffled, extra])
    assert len(four.holes) == 3
    assert four.misses[0].mask_index == 7
    assert "surplus" in four.misses[0].reason
    assert number_holes([]).holes == ()


def ground_truth_masks(frame, labels, cell):
    """Opening masks (one per hole) from the segmentation: the bar's and the rings' pixels
    on the ground-truth top face bound openings; each opening is the hole whose ring pixels
    it holds (the top face's fill boxes are coplanar with the rings, so labels alone mix)."""
    seg = labels.image(frame.extras["segmentation"])
    p_camera = frame.intrinsics.deproject_image(frame.extras["depth_true"])
    z_bar = (cell.scene.T_base_bar.inverse() @ frame.T_base_camera).transform(p_camera)[..., 2]
    holes = [f"hole{i}" for i in range(cell.scene.bar.n_holes)]
    bar = np.isin(seg, [labels.id(name) for name in ("bar", *holes)])
    top = bar & (np.abs(z_bar) < 0.05 * MM)
    openings, _ = ndimage.label(ndimage.binary_fill_holes(top) & ~top)
    masks = []
    for name in holes:
        ids = openings[(seg == labels.id(name)) & (openings > 0)]
        masks.append(openings == np.bincount(ids).argmax() if ids.size else np.zeros_like(top))
    return masks


@pytest.fixture(scope="module")
def rendered():
    """Frames of three scenes under D435 noise: (cell, frame, ground-truth masks)."""
    frames = []
    for seed in (0, 1, 2):
        cell = SimCell.from_seed(seed)
        with SimRGBDCamera(cell, np.random.default_rng(seed), D435_NOISE) as camera:
            frame = camera.capture()
            frames.append((cell, frame, ground_truth_masks(frame, camera.labels, cell)))
    return frames


@pytest.mark.parametrize("morph", ["perfect", "eroded", "dilated"])
def test_rendered_masks_give_hole_poses_within_a_millimetre(rendered, morph):
    errors, angles = [], []
    for cell, frame, masks in rendered:
        if morph == "eroded":
            masks = [ndimage.binary_erosion(m) for m in masks]
        elif morph == "dilated":
            masks = [ndimage.binary_dilation(m) for m in masks]
        detections = localize_holes(masks, frame.depth, frame.intrinsics, frame.T_base_camera)
        assert detections.numbered
        assert [h.index for h in detections.holes] == [0, 1, 2]
        assert [h.mask_index for h in detections.holes] == [0, 1, 2]  # the true identities
        for hole, truth in zip(detections.holes, cell.scene.hole_poses(), strict=True):
            distance, _ = hole.T_base_hole.distance(truth)
            errors.append(distance)
            z, z_true = hole.T_base_hole.rotation_matrix[:, 2], truth.rotation_matrix[:, 2]
            angles.append(np.degrees(np.arccos(np.clip(z @ z_true, -1.0, 1.0))))
            x, x_true = hole.T_base_hole.rotation_matrix[:, 0], truth.rotation_matrix[:, 0]
            assert x @ x_true > np.cos(np.radians(3.0))  # x along the bar, hole 0 → 2
            T_base_camera = hole.T_base_hole @ hole.T_camera_hole.inverse()
            assert T_base_camera.distance(frame.T_base_camera)[0] < 1e-9
    assert np.median(errors) < 1 * MM  # the requirement
    assert np.median(errors) < 0.3 * MM  # what it is (docs/localization.md)
    assert max(errors) < 0.5 * MM
    assert np.median(angles) < 1.5


def test_the_joint_fit_is_no_worse_than_each_hole_on_its_own_on_clean_frames(rendered):
    per_hole, joint, per_axis, joint_axis = [], [], [], []
    for cell, frame, masks in rendered:
        bar = cell.scene.bar
        prior = BarPrior(bar.n_holes, bar.hole_spacing, hole_radius=bar.hole_radius)
        args = (masks, frame.depth, frame.intrinsics, frame.T_base_camera)
        alone, fitted = localize_holes(*args), localize_holes(*args, prior=prior)
        assert alone.bar is None
        assert fitted.bar.consistent
        assert fitted.bar.outliers == ()
        assert [h.index for h in fitted.holes] == [0, 1, 2]
        assert fitted.bar.T_base_bar.distance(cell.scene.T_base_bar)[0] < 0.3 * MM
        for a, j, truth in zip(alone.holes, fitted.holes, cell.scene.hole_poses(), strict=True):
            per_hole.append(a.T_base_hole.distance(truth)[0])
            joint.append(j.T_base_hole.distance(truth)[0])
            z = truth.rotation_matrix[:, 2]
            per_axis.append(np.arccos(np.clip(a.T_base_hole.rotation_matrix[:, 2] @ z, -1, 1)))
            joint_axis.append(np.arccos(np.clip(j.T_base_hole.rotation_matrix[:, 2] @ z, -1, 1)))
    # measured: median 0.074 → 0.033 mm, max 0.105 → 0.098 mm, axis median 0.52° → 0.31°
    assert np.median(joint) <= np.median(per_hole)
    assert max(joint) <= max(per_hole)
    assert np.median(joint_axis) <= np.median(per_axis)


def test_a_frame_without_the_bar_gives_an_empty_result():
    cell = SimCell.from_seed(5, ranges=PlacementRanges(x=(1.1, 1.1)))  # out of view
    with SimRGBDCamera(cell, np.random.default_rng(5), D435_NOISE) as camera:
        frame = camera.capture()
        seg = camera.labels.image(frame.extras["segmentation"])
        assert not np.any(seg == camera.labels.id("bar"))
        masks = ground_truth_masks(frame, camera.labels, cell)
    v, u = np.mgrid[0:480, 0:640]
    spot = np.hypot(u - 320, v - 300) < 6  # a hallucinated opening on the table
    for given in ([], masks, [spot]):
        detections = localize_holes(given, frame.depth, frame.intrinsics, frame.T_base_camera)
        assert detections.holes == ()
        assert not detections.numbered
        assert len(detections.misses) == len(given)


def test_extrinsics_only_move_the_result(rng):
    _, _, mask, depth = opening(rng)
    T_base_camera = Pose([0.5, -0.26, 0.46], quat_exp([0.9, 0.0, 0.0]))
    hole = localize_hole(mask, depth, K, T_base_camera)
    alone = localize_hole(mask, depth, K)
    assert hole.T_camera_hole.distance(alone.T_camera_hole) == pytest.approx((0.0, 0.0), abs=1e-12)
    expected = T_base_camera @ hole.T_camera_hole
    assert hole.T_base_hole.distance(expected) == pytest.approx((0.0, 0.0), abs=1e-12)
