"""Accuracy of the geometric half of hole localisation in the twin (docs/localization.md).

For N seeded scenes: hole centre and axis errors of `localize_holes` against the scene's
ground truth, for perfect opening masks and masks eroded / dilated by one pixel, at D435-like
depth noise σ = 0.1, 0.5 and 1 mm at the holes' depth with 1 mm quantisation (and the
default `D435_NOISE`'s invalid pixels), each hole on its own and (the "+ joint fit" rows)
fitted jointly to the bar's geometry (`hrca.vision.bar_fit`, on the same depth); the radius
bias of crack-midpoint rims against mask pixel centres; the classical baseline's detection
rate and error, on its own and with the joint fit; one mask per scene too large (dilated by
2 or 3 px, or grown by 3 or 6 px to one side), each hole on its own against the joint fit;
the extrinsics error of a ChArUco board at a known pose. With ``--learned M``: the shipped
Mask R-CNN's masks on M more scenes (seeds 1000 on, D435_NOISE), on their own against the
joint fit.

Perfect masks here are geometric: the pixels whose centre ray meets the top plane inside the
hole's rim circle and sees the hole's wall or what lies below (not an occluder).

Run:  python benchmarks/localization_accuracy.py [--scenes N] [--learned M]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
from scipy import ndimage

from hrca.geometry import Pose, quat_exp
from hrca.randomness import Stream, stream
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.depth_noise import D435_NOISE
from hrca.sim.model import BoardPlate, cell_model, paint_board
from hrca.vision.calibration import CharucoBoard, camera_from_board, observe_board
from hrca.vision.classical import detect_holes
from hrca.vision.detections import BarPrior
from hrca.vision.localize import localize_holes


def opening_masks(cell, frame, labels):
    """Geometric opening masks (one per hole) of a frame."""
    k = frame.intrinsics
    v, u = np.mgrid[0 : k.height, 0 : k.width]
    rays = k.rays(u, v)
    T_camera_base = frame.T_base_camera.inverse()
    seen = labels.image(frame.extras["segmentation"])
    masks = []
    for i, T_base_hole in enumerate(cell.scene.hole_poses()):
        T = T_camera_base @ T_base_hole
        axis, centre = T.rotation_matrix[:, 2], T.position
        hit = rays * ((axis @ centre) / (rays @ axis))[..., None]
        inside = np.linalg.norm(hit - centre, axis=-1) < cell.scene.bar.hole_radius
        visible = np.isin(seen, [labels.id(f"hole{i}"), labels.id("table"), 0])
        masks.append(inside & visible)
    return masks


def errors(cell, detections):
    """Centre errors [mm] and axis errors [deg] of numbered holes."""
    truth = cell.scene.hole_poses()
    centre, axis = [], []
    for hole in detections.holes:
        if hole.index is None or hole.index >= len(truth):
            continue
        distance, _ = hole.T_base_hole.distance(truth[hole.index])
        z = hole.T_base_hole.rotation_matrix[:, 2] @ truth[hole.index].rotation_matrix[:, 2]
        centre.append(distance * 1e3)
        axis.append(np.degrees(np.arccos(np.clip(z, -1.0, 1.0))))
    return centre, axis


def summary(name, centre, axis, count=None, extra=""):
    c, a = np.asarray(centre), np.asarray(axis)
    found = "" if count is None else f"  found {len(c)}/{count}"
    print(
        f"{name:34s} centre median {np.median(c):.3f} p90 {np.percentile(c, 90):.3f} mm   "
        f"axis median {np.median(a):.2f} p90 {np.percentile(a, 90):.2f}°{found}{extra}"
    )


def bar_prior(cell):
    """The prior with the bar's geometry: the holes are fitted jointly."""
    bar = cell.scene.bar
    return BarPrior(bar.n_holes, bar.hole_spacing, hole_radius=bar.hole_radius)


def fit_notes(fits):
    """Outliers and inconsistent fits of a row's joint fits."""
    outliers = sum(len(f.outliers) for f in fits if f is not None)
    inconsistent = sum(not f.consistent for f in fits if f is not None)
    return f"  outliers {outliers}, inconsistent {inconsistent}"


def grown(mask, px, angle):
    """The mask grown by `px` pixels towards image angle `angle` [rad] (a mask too large on
    one side), or dilated by `px` on all sides where angle is None."""
    if angle is None:
        return ndimage.binary_dilation(mask, iterations=px)
    out = mask.copy()
    for t in range(1, px + 1):
        shift = (t * np.sin(angle), t * np.cos(angle))
        out |= ndimage.shift(mask.astype(np.float64), shift, order=0) > 0.5
    return out


def one_mask_too_large(scenes):
    """Per scene and hole, that hole's mask too large (σ 0.5 mm depth): its error and the
    others' (against the true hole of each mask, whatever the numbering), each hole on its
    own against the joint fit."""
    rng = np.random.default_rng(1)
    depths = []
    for cell, frame, _ in scenes:
        z = np.mean([h.position[2] for h in cell.scene.hole_poses()])
        depth_at_holes = np.linalg.norm(frame.T_base_camera.position - [0.5, 0.0, z])
        noise = replace(D435_NOISE, axial_coefficient=0.5e-3 / depth_at_holes**2)
        depths.append(noise.apply(frame.extras["depth_true"], frame.intrinsics, rng))
    for name, px, sided in (
        ("dilated 2 px", 2, False),
        ("grown 3 px to one side", 3, True),
        ("grown 6 px to one side", 6, True),
    ):
        bad = {"per hole": [], "joint fit": []}
        others = {"per hole": [], "joint fit": []}
        radius, flagged = [], 0
        for (cell, frame, masks), depth in zip(scenes, depths, strict=True):
            truth = cell.scene.hole_poses()
            for k in range(len(masks)):
                angle = rng.uniform(-np.pi, np.pi) if sided else None
                given = [grown(m, px, angle) if i == k else m for i, m in enumerate(masks)]
                for label, prior in (("per hole", None), ("joint fit", bar_prior(cell))):
                    detections = localize_holes(
                        given, depth, frame.intrinsics, frame.T_base_camera, prior=prior
                    )
                    for hole in detections.holes:  # mask i is hole i's
                        error = hole.T_base_hole.distance(truth[hole.mask_index])[0] * 1e3
                        (bad if hole.mask_index == k else others)[label].append(error)
                    if detections.bar is not None:
                        for fitted in detections.bar.holes:
                            if fitted.measured.mask_index == k:
                                radius.append(fitted.radius_residual * 1e3)
                                flagged += fitted.outlier
        cases = sum(len(m) for _, _, m in scenes)
        print(
            f"one mask {name}: found {len(bad['per hole'])}/{cases}, its radius "
            f"{np.median(radius):+.2f} mm off (median), flagged {flagged}"
        )
        for label in ("per hole", "joint fit"):
            b, o = np.asarray(bad[label]), np.asarray(others[label])
            print(
                f"  {label:9s}  that hole median {np.median(b):.3f} p90 "
                f"{np.percentile(b, 90):.3f} max {b.max():.3f} mm   the others median "
                f"{np.median(o):.3f} p90 {np.percentile(o, 90):.3f} max {o.max():.3f} mm"
            )


def learned_masks(n):
    """The shipped Mask R-CNN on n scenes (seeds 1000 on, D435_NOISE), each hole on its own
    against the joint fit."""
    from hrca.vision.model import detect, shipped_model

    model = shipped_model().model
    rows = {"per hole": ([], []), "joint fit": ([], [])}
    fits = []
    for seed in range(1000, 1000 + n):
        cell = SimCell.from_seed(seed)
        with SimRGBDCamera(cell, stream(seed, Stream.CAMERA_NOISE), D435_NOISE) as camera:
            frame = camera.capture()
        masks = [d.mask for d in detect(model, frame.color, 0.5)]
        for label, prior in (("per hole", None), ("joint fit", bar_prior(cell))):
            detections = localize_holes(
                masks, frame.depth, frame.intrinsics, frame.T_base_camera, prior=prior
            )
            c, a = errors(cell, detections)
            rows[label][0].extend(c)
            rows[label][1].extend(a)
            if prior is not None:
                fits.append(detections.bar)
    for label, (c, a) in rows.items():
        notes = fit_notes(fits) if label == "joint fit" else ""
        summary(f"learned, {label}", c, a, 3 * n, f"  max {max(c):.3f} mm{notes}")


def calibration_errors():
    board = CharucoBoard()
    width, height = board.size
    flip = Pose(np.zeros(3), quat_exp([np.pi / 2, 0.0, 0.0]))
    import mujoco

    cell = SimCell.from_seed(0)
    for T_base_plate in (
        Pose([0.50, 0.0, 0.13]),
        Pose([0.47, -0.02, 0.14], quat_exp([0.25, 0.0, 0.1])),
        Pose([0.52, 0.02, 0.12], quat_exp([0.15, 0.05, -0.1])),
    ):
        plate = BoardPlate(T_base_plate, (width, height), (900, 600))
        model = cell_model(cell.scene, cell.tool, plate)
        paint_board(model, board.image(100))
        data = mujoco.MjData(model)
        data.qpos[:] = cell.data.qpos
        mujoco.mj_forward(model, data)
        twin = SimpleNamespace(model=model, data=data)
        with SimRGBDCamera(twin, np.random.default_rng(0), None, segmentation=False) as camera:
            frame = camera.capture()
        seen = observe_board(frame.color, frame.intrinsics, board)
        T_base_board = T_base_plate @ Pose([-width / 2, height / 2, 0.0]) @ flip
        position, angle = camera_from_board(seen, T_base_board).distance(frame.T_base_camera)
        print(
            f"board at {np.round(T_base_plate.position, 3)}: {seen.n_corners} corners, "
            f"reprojection {seen.rms_reprojection:.3f} px, camera error {position * 1e3:.2f} mm "
            f"{np.degrees(angle):.3f}°"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--learned", type=int, default=0, help="scenes for the learned masks")
    args = parser.parse_args()
    scenes = []
    for seed in range(args.scenes):
        cell = SimCell.from_seed(seed)
        with SimRGBDCamera(cell, stream(seed, Stream.CAMERA_NOISE), None) as camera:
            frame = camera.capture()
            scenes.append((cell, frame, opening_masks(cell, frame, camera.labels)))
    rng = np.random.default_rng(0)
    for sigma_mm in (0.1, 0.5, 1.0):
        for morph in ("perfect", "eroded 1 px", "dilated 1 px"):
            centre, axis, joint_centre, joint_axis, fits = [], [], [], [], []
            for cell, frame, masks in scenes:
                z = np.mean([h.position[2] for h in cell.scene.hole_poses()])
                depth_at_holes = np.linalg.norm(frame.T_base_camera.position - [0.5, 0.0, z])
                noise = replace(D435_NOISE, axial_coefficient=sigma_mm * 1e-3 / depth_at_holes**2)
                depth = noise.apply(frame.extras["depth_true"], frame.intrinsics, rng)
                if morph.startswith("eroded"):
                    masks = [ndimage.binary_erosion(m) for m in masks]
                elif morph.startswith("dilated"):
                    masks = [ndimage.binary_dilation(m) for m in masks]
                detections = localize_holes(masks, depth, frame.intrinsics, frame.T_base_camera)
                c, a = errors(cell, detections)
                centre += c
                axis += a
                detections = localize_holes(
                    masks, depth, frame.intrinsics, frame.T_base_camera, prior=bar_prior(cell)
                )
                c, a = errors(cell, detections)
                joint_centre += c
                joint_axis += a
                fits.append(detections.bar)
            summary(f"σ {sigma_mm} mm, {morph}", centre, axis, 3 * len(scenes))
            summary("  + joint fit", joint_centre, joint_axis, 3 * len(scenes), fit_notes(fits))
    radius = []
    for cell, frame, masks in scenes:
        detections = localize_holes(masks, frame.extras["depth_true"], frame.intrinsics)
        radius += [(h.radius - cell.scene.bar.hole_radius) * 1e3 for h in detections.holes]
    pixel = np.mean([f.extras["depth_true"][m].mean() for _, f, ms in scenes for m in ms]) / 615
    print(
        f"radius bias, perfect depth and masks: {np.mean(radius):+.3f} mm "
        f"(half a pixel there: {pixel / 2 * 1e3:.3f} mm)"
    )
    classical = {"": ([], [], []), "  + joint fit": ([], [], [])}
    count, fits = 0, []
    for cell, frame, _ in scenes:
        noisy = D435_NOISE.apply(frame.extras["depth_true"], frame.intrinsics, rng)
        frame = replace(frame, depth=noisy)
        for label, prior in classical.items():
            detections = detect_holes(frame, prior=bar_prior(cell) if label else None)
            c, a = errors(cell, detections)
            centre, axis, false = prior
            false.append(sum(e > 3.0 for e in c))
            centre += [e for e in c if e <= 3.0]
            axis += [e for e, d in zip(a, c, strict=True) if d <= 3.0]
            if label:
                fits.append(detections.bar)
        count += 3
    centre, axis, false = classical[""]
    summary("classical, D435_NOISE", centre, axis, count)
    print(f"classical: {sum(false)} wrong or misnumbered holes")
    centre, axis, false = classical["  + joint fit"]
    summary("  + joint fit", centre, axis, count, fit_notes(fits))
    print(f"classical + joint fit: {sum(false)} wrong or misnumbered holes")
    one_mask_too_large(scenes)
    calibration_errors()
    if args.learned:
        learned_masks(args.learned)


if __name__ == "__main__":
    main()
