"""One RGB-D frame of a randomised scene, with its ground truth, as files readable without
hrca (the job behind ``hrca sim view``).

`export_view(seed, out_dir)` builds ``SimCell.from_seed(seed)``, captures one frame with
`SimRGBDCamera` and writes four files into `out_dir`:

``color.png``
    8-bit RGB, 640 × 480.
``depth.png``
    16-bit greyscale PNG (Pillow mode "I;16"): depth along the optical axis in whole
    millimetres (1 unit = 0.001 m), 0 where invalid, aligned to ``color.png``.
``segmentation.png``
    8-bit greyscale PNG: the semantic label id of each pixel; ``labels`` in camera.json
    names them (0 is "background").
``camera.json``
    ``{"format": "hrca.sim.view", "version": 1, ...}`` with SI units and quaternions
    (w, x, y, z) in the robot base frame:

    - ``seed``, ``time`` [s]: the scene's seed and the simulated time of the frame;
    - ``files``: the names of the three images;
    - ``image``: ``width``, ``height`` [px];
    - ``intrinsics``: pinhole ``fx``, ``fy``, ``cx``, ``cy`` [px] and ``distortion``
      (k1, k2, p1, p2, k3); pixel (u, v) = (column, row), integer coordinates at pixel
      centres, (0, 0) the centre of the top-left pixel (as OpenCV and the RealSense SDK);
    - ``T_base_camera``: ``position`` [m] and ``quaternion_wxyz`` of the optical frame
      (x right, y down, z forward) in the base frame, so that a pixel (u, v) with depth z
      is the point T_base_camera · (z (u - cx) / fx, z (v - cy) / fy, z);
    - ``depth``: ``unit`` [m] (0.001), ``invalid`` (0), and ``noise``: the `DepthNoise`
      parameters used (null: perfect depth, rounded to the unit);
    - ``labels``: list of label names, ``labels[k]`` is label id k of segmentation.png;
    - ``bar``: ``length``, ``width``, ``thickness``, ``hole_radius`` [m] and
      ``T_base_bar`` (origin at the centre of the bar's top face, x along the bar, z up);
    - ``holes``: per hole ``index``, ``position``, ``quaternion_wxyz`` of T_base_hole
      (origin at the centre of the opening on the top face, z along the hole axis out of
      the bar) and ``label`` (its name in ``labels``);
    - ``target_hole``: the index of the hole the task should use.

The hole poses are ground truth for evaluation; nothing in the pipeline may read them.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from hrca.devices import RGBDFrame
from hrca.errors import InvalidInputError
from hrca.jsonfile import write_json
from hrca.randomness import Stream, stream
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.depth_noise import D435_NOISE, DEPTH_UNIT, DepthNoise
from hrca.sim.labels import SemanticLabels
from hrca.sim.scene import Scene

FORMAT = "hrca.sim.view"
VERSION = 1
COLOR_FILE, DEPTH_FILE, SEGMENTATION_FILE, CAMERA_FILE = (
    "color.png",
    "depth.png",
    "segmentation.png",
    "camera.json",
)


@dataclass(frozen=True, eq=False)
class ViewExport:
    """What `export_view` wrote: the files, the frame and its ground truth.

    Parameters
    ----------
    seed : int
        The scene's seed.
    scene : Scene
        The scene rendered (its ground truth).
    frame : RGBDFrame
        The frame captured.
    labels : SemanticLabels
        What each geom id of the segmentation is.
    color_path, depth_path, segmentation_path, camera_path : pathlib.Path
        The four files written.
    """

    seed: int
    scene: Scene
    frame: RGBDFrame
    labels: SemanticLabels
    color_path: Path
    depth_path: Path
    segmentation_path: Path
    camera_path: Path

    @property
    def valid_fraction(self) -> float:
        """Fraction of pixels with a depth."""
        return float(np.count_nonzero(self.frame.depth) / self.frame.depth.size)


def export_view(
    seed: int, out_dir: str | Path, noise: DepthNoise | None = D435_NOISE
) -> ViewExport:
    """Render scene `seed` once and write its four files into `out_dir`.

    color.png, depth.png, segmentation.png and camera.json (see the module docstring);
    `out_dir` is created if missing.

    Parameters
    ----------
    seed : int
        Seed of the scene (bar placement, target hole, appearance) and of the depth noise.
    out_dir : str or pathlib.Path
        Output folder.
    noise : DepthNoise or None
        Depth errors (default: a D435 at close range); None for perfect depth.

    Raises
    ------
    InvalidInputError
        If `seed` is not an integer ≥ 0.
    DeviceError
        If there is no headless OpenGL to render with.
    OSError
        If the files cannot be written.
    """
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise InvalidInputError(f"seed must be an integer ≥ 0, got {seed!r}")
    seed = int(seed)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cell = SimCell.from_seed(seed)
    with SimRGBDCamera(cell, stream(seed, Stream.CAMERA_NOISE), noise) as camera:
        frame = camera.capture()
    labels = camera.labels
    paths = [out_dir / name for name in (COLOR_FILE, DEPTH_FILE, SEGMENTATION_FILE)]
    Image.fromarray(frame.color).save(paths[0])
    Image.fromarray(depth_to_millimetres(frame.depth)).save(paths[1])
    Image.fromarray(labels.image(frame.extras["segmentation"])).save(paths[2])
    camera_path = out_dir / CAMERA_FILE
    write_json(camera_path, view_document(seed, cell.scene, frame, labels, noise))
    return ViewExport(seed, cell.scene, frame, labels, *paths, camera_path)


def depth_to_millimetres(depth: np.ndarray) -> np.ndarray:
    """Depth (H, W) [m] as (H, W) uint16 whole millimetres.

    0 stays 0; depth beyond 65.535 m clips.
    """
    return np.clip(np.rint(np.asarray(depth) / DEPTH_UNIT), 0, np.iinfo(np.uint16).max).astype(
        np.uint16
    )


def camera_fields(frame: RGBDFrame, noise: DepthNoise | None) -> dict[str, Any]:
    """What a camera JSON says of the frame.

    ``image`` size, pinhole ``intrinsics``, ``T_base_camera`` (the optical frame) and the
    ``depth`` encoding (with the noise model `noise`, or None). Shared by ``hrca sim view``
    and the synthetic datasets.

    Raises
    ------
    InvalidInputError
        If the frame has no camera pose.
    """
    k = frame.intrinsics
    if frame.T_base_camera is None:
        raise InvalidInputError("the frame has no camera pose (T_base_camera)")
    return {
        "image": {"width": k.width, "height": k.height},
        "intrinsics": {
            "model": "pinhole",
            "fx": k.fx,
            "fy": k.fy,
            "cx": k.cx,
            "cy": k.cy,
            "distortion": list(k.distortion),
            "pixel_centres": "integer (u, v) = (column, row); (0, 0) is the top-left pixel",
        },
        "T_base_camera": {
            **frame.T_base_camera.to_dict(),
            "frame": "optical: x right, y down, z forward",
        },
        "depth": {
            "unit": DEPTH_UNIT,
            "invalid": 0,
            "along": "optical axis (z of the camera frame)",
            "noise": None if noise is None else noise.to_dict(),
        },
    }


def view_document(
    seed: int, scene: Scene, frame: RGBDFrame, labels: SemanticLabels, noise: DepthNoise | None
) -> dict[str, Any]:
    """The camera.json document of a frame (see the module docstring)."""
    bar = scene.bar
    return {
        "format": FORMAT,
        "version": VERSION,
        "seed": seed,
        "time": frame.time,
        "files": {"color": COLOR_FILE, "depth": DEPTH_FILE, "segmentation": SEGMENTATION_FILE},
        **camera_fields(frame, noise),
        "labels": list(labels.names),
        "bar": {
            "length": bar.length,
            "width": bar.width,
            "thickness": bar.thickness,
            "hole_radius": bar.hole_radius,
            "T_base_bar": scene.T_base_bar.to_dict(),
        },
        "holes": [
            {"index": i, **pose.to_dict(), "label": f"hole{i}"}
            for i, pose in enumerate(scene.hole_poses())
        ],
        "target_hole": scene.target_hole,
    }
