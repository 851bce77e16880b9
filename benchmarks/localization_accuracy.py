"""Accuracy of the geometric half of hole localisation in the twin (docs/localization.md).

For N seeded scenes: hole centre and axis errors of `localize_holes` against the scene's
ground truth, for perfect opening masks and masks eroded / dilated by one pixel, at D435-like
depth noise σ = 0.1, 0.5 and 1 mm at the holes' depth with 1 mm quantisation (and the
default `D435_NOISE`'s invalid pixels); the radius bias of crack-midpoint rims against mask
pixel centres; the classical baseline's detection rate and error; the extrinsics error of a
ChArUco board at a known pose.

Perfect masks here are geometric: the pixels whose centre ray meets the top plane inside the
hole's rim circle and sees the hole's wall or what lies below (not an occluder).

Run:  python benchmarks/localization_accuracy.py [--scenes N]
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


def summary(name, centre, axis, count=None):
    c, a = np.asarray(centre), np.asarray(axis)
    found = "" if count is None else f"  found {len(c)}/{count}"
    print(
        f"{name:34s} centre median {np.median(c):.3f} p90 {np.percentile(c, 90):.3f} mm   "
        f"axis median {np.median(a):.2f} p90 {np.percentile(a, 90):.2f}°{found}"
    )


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
            centre, axis = [], []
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
            summary(f"σ {sigma_mm} mm, {morph}", centre, axis, 3 * len(scenes))
    radius = []
    for cell, frame, masks in scenes:
        detections = localize_holes(masks, frame.extras["depth_true"], frame.intrinsics)
        radius += [(h.radius - cell.scene.bar.hole_radius) * 1e3 for h in detections.holes]
    pixel = np.mean([f.extras["depth_true"][m].mean() for _, f, ms in scenes for m in ms]) / 615
    print(
        f"radius bias, perfect depth and masks: {np.mean(radius):+.3f} mm "
        f"(half a pixel there: {pixel / 2 * 1e3:.3f} mm)"
    )
    centre, axis, count, false = [], [], 0, 0
    for cell, frame, _ in scenes:
        noisy = D435_NOISE.apply(frame.extras["depth_true"], frame.intrinsics, rng)
        frame = replace(frame, depth=noisy)
        detections = detect_holes(frame)
        c, a = errors(cell, detections)
        false += sum(e > 3.0 for e in c)
        centre += [e for e in c if e <= 3.0]
        axis += [e for e, d in zip(a, c, strict=True) if d <= 3.0]
        count += 3
    summary("classical, D435_NOISE", centre, axis, count)
    print(f"classical: {false} wrong or misnumbered holes")
    calibration_errors()


if __name__ == "__main__":
    main()
