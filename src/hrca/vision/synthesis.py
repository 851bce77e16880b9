"""Synthetic training frames for the hole detector, rendered from the twin and labelled from
its geometry (`hrca.vision.dataset.HoleDataset` reads them).

`synthesize(n, seed, out_dir)` renders n frames of randomised scenes and writes, for frame k
(``NNNNN`` = k with five digits):

``NNNNN.png``
    8-bit RGB, 640 × 480.
``NNNNN.json``
    labelme file (`hrca.vision.labelme`): one ``polygon`` per visible hole opening, label
    ``hole``, ``group_id`` the hole index 0, 1, 2 along the bar (from its −x end).
``NNNNN_depth.png``
    16-bit greyscale PNG: depth along the optical axis in whole millimetres, 0 = invalid,
    aligned to the colour image (D435-like noise).
``NNNNN_camera.json``
    ``{"format": "hrca.vision.camera", "version": 1}``: ``image`` (width, height),
    ``intrinsics`` (fx, fy, cx, cy [px], distortion, pixel centres as in camera.json of
    ``hrca sim view``), ``T_base_camera`` (position [m], quaternion_wxyz of the optical frame
    x right, y down, z forward), ``depth`` (unit 0.001 m, invalid 0, noise parameters), and
    the ground truth ``scene`` (seed, T_base_bar, hole poses, each hole's
    ``visible_fraction``) for evaluation only.

and ``dataset.json`` (``{"format": "hrca.vision.synthetic", "version": 1}``: seed, n, the
`SynthConfig`, the frame names).

Labels come from the geometry (`hrca.vision.hole_labels`): each hole's rim (a circle of the
hole radius in the bar's top face) is projected into the image as a 64-point polygon; its
pixels count as visible where the true depth is not in front of the top face's plane (so the
gripper, the bolt or the bar itself occlude). A hole is labelled when at least
`SynthConfig.min_visible` of its opening is seen; a partly occluded one gets the outline of
its visible part.

Randomised per frame: the bar's place, yaw, height and slide in the jaws, a turn about its
long axis, the light and all colours (`hrca.sim.scene.random_appearance`), the arm's pose
(the gripper and bolt above the bar, partly in view), and flat markings on the table:
ellipses (some hole-sized and dark), strokes and patches painted into the colour image on
table pixels only, never over the bar, the fixture or the robot. The twin has no distractor
objects; the markings are painted, so they have no depth of their own.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from PIL import Image

from hrca.devices import RGBDFrame
from hrca.errors import InvalidInputError, UnreachablePoseError
from hrca.geometry import Pose, quat_exp, quat_multiply
from hrca.jsonfile import write_json
from hrca.sim.arm import READY
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.depth_noise import D435_NOISE
from hrca.sim.scene import BarGeometry, PlacementRanges, Scene, random_appearance
from hrca.sim.view import camera_fields, depth_to_millimetres
from hrca.vision.hole_labels import hole_rim, label_hole
from hrca.vision.labelme import Annotation, write_labelme

log = logging.getLogger(__name__)

DATASET_FORMAT, CAMERA_FORMAT, VERSION = "hrca.vision.synthetic", "hrca.vision.camera", 1
#: Ranges of the training scenes: wider than the task's `PlacementRanges`, so that holes
#: leave the image, turn away and shrink.
WIDE_RANGES = PlacementRanges(
    x=(0.38, 0.62), y=(-0.12, 0.10), yaw_deg=(-60.0, 60.0), slide=(-0.02, 0.02)
)

#: progress(done, total)
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class SynthConfig:
    """How synthetic frames are randomised.

    Parameters
    ----------
    ranges : PlacementRanges
        Place x, y [m], yaw [deg] and slide [m] of the bar (its height is `bar_top`).
    bar_top : tuple of float
        Range of the height of the bar's top face above the table [m].
    roll_fraction, max_roll_deg : float
        Fraction of frames with the bar turned about its long axis, by up to ± this [deg].
    gripper_fraction : float
        Fraction of frames with the tool moved above the bar (else at the home pose).
    max_markings : int
        At most this many painted table markings per frame (uniform from 0).
    min_visible : float
        A hole is labelled when this fraction of its opening is seen.
    depth_noise : bool
        D435-like depth noise (else perfect depth, rounded to 1 mm).

    Raises
    ------
    InvalidInputError
        If a fraction is outside [0, 1], max_markings < 0, max_roll_deg outside [0, 90) or
        bar_top is not a range of positive heights.
    """

    ranges: PlacementRanges = WIDE_RANGES
    bar_top: tuple[float, float] = (0.10, 0.16)
    roll_fraction: float = 0.4
    max_roll_deg: float = 35.0
    gripper_fraction: float = 0.7
    max_markings: int = 10
    min_visible: float = 0.5
    depth_noise: bool = True

    def __post_init__(self) -> None:
        for name in ("roll_fraction", "gripper_fraction", "min_visible"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise InvalidInputError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.max_markings < 0 or not 0.0 <= self.max_roll_deg < 90.0:
            raise InvalidInputError("max_markings must be ≥ 0 and max_roll_deg in [0, 90)")
        if not 0.0 < self.bar_top[0] <= self.bar_top[1]:
            raise InvalidInputError(f"bar_top must be a range of heights > 0, got {self.bar_top}")

    @classmethod
    def nominal(cls) -> SynthConfig:
        """The task's placements (`PlacementRanges`, all holes in view), the arm at home,
        with markings and depth noise: the held-out check of the shipped model.

        Returns
        -------
        SynthConfig
        """
        ranges = PlacementRanges()
        return cls(
            ranges=ranges,
            bar_top=(ranges.bar_top, ranges.bar_top),
            roll_fraction=0.0,
            gripper_fraction=0.0,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form.

        Returns
        -------
        dict
            The fields, nested dataclasses as dicts.
        """
        return asdict(self)


@dataclass(frozen=True, eq=False)
class SyntheticFrame:
    """One rendered frame with its labels.

    Parameters
    ----------
    scene : Scene
        The randomised scene (its ground truth).
    frame : RGBDFrame
        The colour image (with the painted markings) and the noisy depth.
    annotation : Annotation
        The labelme annotation of the visible holes (image_path empty).
    visible_fraction : (n_holes,) array
        Fraction of each hole's opening that the camera sees.
    """

    scene: Scene
    frame: RGBDFrame
    annotation: Annotation
    visible_fraction: NDArray


def frame_seed(seed: int, index: int) -> int:
    """The scene seed of a frame of a dataset.

    Parameters
    ----------
    seed : int
        The dataset's seed.
    index : int
        The frame's index in the dataset.

    Returns
    -------
    int
        A 32-bit hash of (seed, index).
    """
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def synthesize(
    n: int,
    seed: int,
    out_dir: str | os.PathLike,
    progress: Progress | None = None,
    config: SynthConfig | None = None,
) -> list[Path]:
    """Render `n` randomised frames into `out_dir` (see the module docstring).

    Parameters
    ----------
    n : int
        Number of frames (≥ 1).
    seed : int
        Dataset seed (≥ 0): frame k is scene `frame_seed(seed, k)`.
    out_dir : str or Path
        Output folder (created).
    progress : callable, optional
        ``progress(done, n)`` after each frame.
    config : SynthConfig, optional
        Randomisation (default: `SynthConfig()`, the training variety).

    Returns
    -------
    list of Path
        The labelme files written.

    Raises
    ------
    InvalidInputError
        If n or seed is not a positive / non-negative integer.
    DeviceError
        If there is no headless OpenGL to render with.
    """
    for name, value, low in (("n", n, 1), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise InvalidInputError(f"{name} must be an integer ≥ {low}, got {value!r}")
    config = config or SynthConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for k in range(int(n)):
        sample = render_frame(frame_seed(int(seed), k), config)
        name = f"{k:05d}"
        Image.fromarray(sample.frame.color).save(out / f"{name}.png")
        Image.fromarray(depth_to_millimetres(sample.frame.depth)).save(out / f"{name}_depth.png")
        write_json(out / f"{name}_camera.json", camera_document(sample, config))
        write_labelme(out / f"{name}.json", replace(sample.annotation, image_path=f"{name}.png"))
        written.append(out / f"{name}.json")
        if progress is not None:
            progress(k + 1, int(n))
    write_json(
        out / "dataset.json",
        {
            "format": DATASET_FORMAT,
            "version": VERSION,
            "seed": int(seed),
            "n": int(n),
            "config": config.to_dict(),
            "hole_group_id": "hole index 0, 1, 2 along the bar from its -x end",
            "frames": [p.stem for p in written],
        },
    )
    log.info("wrote %d synthetic frames to %s", n, out)
    return written


def render_frame(scene_seed: int, config: SynthConfig) -> SyntheticFrame:
    """Render a randomised scene, paint the table markings and label the holes.

    Parameters
    ----------
    scene_seed : int
        Seed of the scene and of every random draw of the frame.
    config : SynthConfig
        The randomisation.

    Returns
    -------
    SyntheticFrame
        The annotation's image_path is left empty.

    Raises
    ------
    DeviceError
        If there is no headless OpenGL to render with.
    """
    rng = np.random.default_rng(scene_seed)
    scene = _random_scene(scene_seed, rng, config)
    cell = SimCell(scene)
    if rng.random() < config.gripper_fraction:
        _place_tool(cell, rng)
    noise = D435_NOISE if config.depth_noise else None
    with SimRGBDCamera(cell, rng, noise) as camera:
        captured = camera.capture()
        labels = camera.labels
    depth_true = captured.extras["depth_true"]
    table = labels.image(captured.extras["segmentation"]) == labels.id("table")
    color = paint_markings(captured.color, table, rng, int(rng.integers(config.max_markings + 1)))
    frame = RGBDFrame(
        color, captured.depth, captured.intrinsics, captured.time, captured.T_base_camera
    )
    T_camera_base = captured.T_base_camera.inverse()
    shapes, visible = [], []
    for index, T_base_hole in enumerate(scene.hole_poses()):
        rim = hole_rim(T_camera_base @ T_base_hole, scene.bar.hole_radius, frame.intrinsics)
        shape, fraction = label_hole(index, rim, depth_true, config.min_visible)
        visible.append(fraction)
        if shape is not None:
            shapes.append(shape)
    k = frame.intrinsics
    annotation = Annotation("", k.width, k.height, tuple(shapes))
    return SyntheticFrame(scene, frame, annotation, np.array(visible))


def _random_scene(scene_seed: int, rng: np.random.Generator, config: SynthConfig) -> Scene:
    r = config.ranges
    bar = BarGeometry()
    yaw = np.radians(rng.uniform(*r.yaw_deg))
    roll = np.radians(rng.uniform(-1.0, 1.0) * config.max_roll_deg)
    if rng.random() >= config.roll_fraction:
        roll = 0.0
    slide = rng.uniform(*r.slide)
    centre = np.array([rng.uniform(*r.x), rng.uniform(*r.y), rng.uniform(*config.bar_top)])
    rotation = quat_multiply(quat_exp([0.0, 0.0, yaw / 2]), quat_exp([roll / 2, 0.0, 0.0]))
    T_base_bar = Pose(centre, rotation) @ Pose([slide, 0.0, 0.0])
    appearance = random_appearance(rng)
    return Scene(scene_seed, T_base_bar, int(rng.integers(bar.n_holes)), bar, appearance, slide)


def _place_tool(cell: SimCell, rng: np.random.Generator) -> None:
    """Put the tool, pointing down (tilted up to ~20°), 3–14 cm above a point near the bar
    (towards the camera, so that the gripper is partly in view and may hide holes); the arm
    stays at home where the IK finds no solution."""
    holes = cell.scene.hole_poses()
    above = holes[int(rng.integers(len(holes)))].position.copy()
    above[:2] += (rng.uniform(-0.07, 0.07), rng.uniform(-0.06, 0.04))
    above[2] += rng.uniform(0.03, 0.14)
    tilt = quat_exp(np.append(rng.uniform(-0.18, 0.18, 2), rng.uniform(-np.pi, np.pi) / 2))
    target = Pose(above, quat_multiply(tilt, [0.0, 1.0, 0.0, 0.0]))
    try:
        cell.reset(cell.ik.solve(target, READY))
    except UnreachablePoseError:
        log.debug("scene %d: tool pose %s unreachable, arm at home", cell.scene.seed, target)


def paint_markings(color: NDArray, table: NDArray, rng: np.random.Generator, count: int) -> NDArray:
    """Paint flat markings (filled ellipses, some small and dark like holes, strokes and
    quadrilateral patches) onto the table.

    Parameters
    ----------
    color : (H, W, 3) uint8 array
        The image (not changed).
    table : (H, W) bool array
        The pixels that may be painted.
    rng : numpy.random.Generator
        Source of the markings' kinds, places, sizes and paints.
    count : int
        Number of markings.

    Returns
    -------
    (H, W, 3) uint8 array
        A new image.
    """
    height, width = table.shape
    out = color.copy()
    for _ in range(count):
        layer = np.zeros((height, width), dtype=np.uint8)
        kind = rng.integers(4)
        centre = (int(rng.integers(width)), int(rng.integers(height)))
        if kind <= 1:  # ellipses; kind 0 hole-sized and dark
            size = rng.uniform(3.0, 9.0) if kind == 0 else rng.uniform(4.0, 40.0)
            axes = (round(size), round(size * rng.uniform(0.5, 1.0)))
            cv2.ellipse(layer, centre, axes, float(rng.uniform(0, 180)), 0, 360, 255, -1)
        elif kind == 2:
            end = (
                centre[0] + int(rng.integers(-120, 121)),
                centre[1] + int(rng.integers(-120, 121)),
            )
            cv2.line(layer, centre, end, 255, int(rng.integers(1, 6)))
        else:
            corners = np.asarray(centre) + rng.uniform(-40.0, 40.0, (4, 2))
            cv2.fillPoly(layer, [np.rint(corners).astype(np.int32)], 255)
        paint = rng.uniform(0, 60, 3) if kind == 0 else rng.uniform(0, 255, 3)
        alpha = (layer.astype(np.float32) / 255.0) * table * rng.uniform(0.5, 1.0)
        alpha = alpha[..., None]
        out = np.rint(out * (1.0 - alpha) + paint * alpha).astype(np.uint8)
    return out


def camera_document(sample: SyntheticFrame, config: SynthConfig) -> dict[str, Any]:
    """The NNNNN_camera.json document of a synthetic frame (see the module docstring).

    Parameters
    ----------
    sample : SyntheticFrame
        The frame and its scene.
    config : SynthConfig
        The randomisation it was rendered with (whether the depth is noisy).

    Returns
    -------
    dict
        JSON-ready.
    """
    frame, scene = sample.frame, sample.scene
    return {
        "format": CAMERA_FORMAT,
        "version": VERSION,
        **camera_fields(frame, D435_NOISE if config.depth_noise else None),
        "scene": {
            "seed": scene.seed,
            "bar": {**asdict(scene.bar), "hole_radius": scene.bar.hole_radius},
            "T_base_bar": scene.T_base_bar.to_dict(),
            "holes": [
                {"index": i, **pose.to_dict(), "visible_fraction": float(f)}
                for i, (pose, f) in enumerate(
                    zip(scene.hole_poses(), sample.visible_fraction, strict=True)
                )
            ],
        },
    }
