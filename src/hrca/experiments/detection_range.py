"""The paper's detection-range experiment in the twin: the bar is turned about its long axis
in the stationary gripper, away from and towards the camera, and each detector (the learned
Mask R-CNN pipeline and the classical OpenCV baseline, both through the same 3-D step) is
scored per hole and angle: detection rate (found within `MATCH_DISTANCE` of the truth and
numbered right) and the 3-D centre error of what it found."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hrca.geometry import Pose, quat_exp
from hrca.jsonfile import write_json
from hrca.randomness import Stream, stream
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.scene import sample_scene
from hrca.vision.pipeline import DETECTORS, make_detector

#: A detection within this distance [m] of the hole's true centre counts as found.
MATCH_DISTANCE = 0.003
#: Default angles [deg] of the bar about its long axis (positive: holes turned towards the
#: camera's side of the table).
ANGLES_DEG = tuple(range(-60, 61, 10))


def _turned_frames(seed: int, angle_deg: float):
    """One rendered frame of scene `seed` with the bar turned about its long axis.

    Turned by `angle_deg` [deg]; returns the frame and the true T_base_hole of every hole.
    """
    scene = sample_scene(seed)
    turn = Pose([0.0, 0.0, 0.0], quat_exp([0.5 * np.radians(angle_deg), 0.0, 0.0]))
    scene = replace(scene, T_base_bar=scene.T_base_bar @ turn)
    cell = SimCell(scene)
    with SimRGBDCamera(cell, stream(seed, Stream.CAMERA_NOISE)) as camera:
        frame = camera.capture()
    return frame, scene.hole_poses()


def detection_range_experiment(
    out_dir: Path,
    angles_deg: tuple[float, ...] = ANGLES_DEG,
    scenes: int = 5,
    progress: Callable[[float], None] | None = None,
) -> dict[str, Any]:
    """Score both detectors over `scenes` placements at each angle.

    Parameters
    ----------
    out_dir : pathlib.Path
        The folder DIR (made if missing).
    angles_deg : tuple of float
        Angles of the bar about its long axis [deg].
    scenes : int
        Placements per angle.
    progress : callable, optional
        Called with each angle [deg] when it is done.

    Returns
    -------
    dict
        The results, also written to DIR/results.json, with DIR/report.md and
        DIR/detection_range.png.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    detectors = {kind: make_detector(kind) for kind in DETECTORS}
    found = {kind: np.zeros((3, len(angles_deg))) for kind in DETECTORS}
    errors: dict[str, list[list[float]]] = {kind: [[] for _ in angles_deg] for kind in DETECTORS}
    for a, angle in enumerate(angles_deg):
        for s in range(scenes):
            frame, truth = _turned_frames(2000 + s, angle)
            for kind, detect in detectors.items():
                by_index = detect(frame).by_index()
                for i, pose in enumerate(truth):
                    hole = by_index.get(i)
                    if hole is None or hole.T_base_hole is None:
                        continue
                    error = float(np.linalg.norm(hole.T_base_hole.position - pose.position))
                    if error <= MATCH_DISTANCE:
                        found[kind][i, a] += 1
                        errors[kind][a].append(1000 * error)
        if progress is not None:
            progress(angle)
    results: dict[str, Any] = {
        "format": "hrca.experiment.detection_range",
        "version": 1,
        "angles_deg": list(angles_deg),
        "scenes_per_angle": scenes,
        "match_distance_mm": 1000 * MATCH_DISTANCE,
    }
    for kind in DETECTORS:
        results[kind] = {
            "detection_rate": (found[kind] / scenes).tolist(),
            "median_error_mm": [float(np.median(e)) if e else None for e in errors[kind]],
        }
    write_json(out_dir / "results.json", results)
    (out_dir / "report.md").write_text(report(results), encoding="utf-8")
    plot(results, out_dir / "detection_range.png")
    return results


def report(results: dict[str, Any]) -> str:
    """The Markdown table of detection rate (mean over the holes) and median error."""
    lines = [
        "# Detection range: the bar turned about its long axis in the stationary gripper",
        "",
        f"{results['scenes_per_angle']} scenes per angle in the MuJoCo twin; a hole counts as "
        f"found within {results['match_distance_mm']:.0f} mm of the truth, numbered right.",
        "",
        "| angle [°] | learned: rate | learned: median [mm] | classical: rate | "
        "classical: median [mm] |",
        "|---:|---:|---:|---:|---:|",
    ]
    for a, angle in enumerate(results["angles_deg"]):
        cells = []
        for kind in DETECTORS:
            rate = np.mean([row[a] for row in results[kind]["detection_rate"]])
            error = results[kind]["median_error_mm"][a]
            cells += [f"{rate:.2f}", "—" if error is None else f"{error:.3f}"]
        lines.append(f"| {angle:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(results: dict[str, Any], path: Path) -> None:
    """Detection rate per hole against the angle, and the median error, for both detectors."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    angles = results["angles_deg"]
    figure, axes = plt.subplots(1, 3, figsize=(12, 3.5))
    for axis, kind in zip(axes[:2], DETECTORS, strict=True):
        for i, rate in enumerate(results[kind]["detection_rate"]):
            axis.plot(angles, rate, "o-", label=f"hole {i}")
        axis.set_title(f"{kind} detector")
        axis.set_xlabel("bar turned [°]")
        axis.set_ylabel("detection rate")
        axis.set_ylim(-0.05, 1.05)
        axis.legend(fontsize=8)
    for kind in DETECTORS:
        errors = [np.nan if e is None else e for e in results[kind]["median_error_mm"]]
        axes[2].plot(angles, errors, "o-", label=kind)
    axes[2].set_xlabel("bar turned [°]")
    axes[2].set_ylabel("median 3-D error [mm]")
    axes[2].legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
