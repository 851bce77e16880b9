"""Training data for the hole detector: synthetic frames from the twin, and a torch Dataset
that reads them (or any folder of labelme-annotated real images) with augmentation.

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

Labels come from the geometry: each hole's rim (a circle of the hole radius in the bar's top
face) is projected into the image as a 64-point polygon; its pixels count as visible where
the true depth is not in front of the top face's plane (so the gripper, the bolt or the bar
itself occlude). A hole is labelled when at least `SynthConfig.min_visible` of its opening is
seen; a partly occluded one gets the outline of its visible part.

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
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from PIL import Image

from hrca.devices import CameraIntrinsics, RGBDFrame
from hrca.errors import FileFormatError, InvalidInputError, UnreachablePoseError
from hrca.geometry import Pose, quat_exp, quat_multiply
from hrca.jsonfile import write_json
from hrca.sim.arm import READY
from hrca.sim.camera import D435_NOISE, SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.scene import BarGeometry, PlacementRanges, Scene, random_appearance
from hrca.sim.view import camera_fields, depth_to_millimetres
from hrca.vision.labelme import (
    HOLE_LABEL,
    Annotation,
    Shape,
    mask_polygon,
    read_image,
    read_labelme,
    write_labelme,
)

log = logging.getLogger(__name__)

DATASET_FORMAT, CAMERA_FORMAT, VERSION = "hrca.vision.synthetic", "hrca.vision.camera", 1
#: Points of a projected rim polygon.
RIM_POINTS = 64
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

    Attributes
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
        with markings and depth noise: the held-out check of the shipped model."""
        ranges = PlacementRanges()
        return cls(
            ranges=ranges,
            bar_top=(ranges.bar_top, ranges.bar_top),
            roll_fraction=0.0,
            gripper_fraction=0.0,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


@dataclass(frozen=True, eq=False)
class SyntheticFrame:
    """One rendered frame with its labels: the scene, the frame, the hole annotation and
    each hole's visible fraction of its opening (n_holes,)."""

    scene: Scene
    frame: RGBDFrame
    annotation: Annotation
    visible_fraction: NDArray


def frame_seed(seed: int, index: int) -> int:
    """The scene seed of frame `index` of a dataset seeded `seed` (a 32-bit hash)."""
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
    """Render scene `scene_seed` with the randomisation of `config`, paint the table
    markings and label the holes (the annotation's image_path is left empty)."""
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


@dataclass(frozen=True, eq=False)
class ProjectedRim:
    """A hole's rim seen by the camera: the polygon (N, 2) [x, y] px, and the plane of the
    opening in the optical frame (a point (3,) [m] and the unit normal (3,) out of the
    bar), with the intrinsics to cast rays."""

    polygon: NDArray
    centre_camera: NDArray
    normal_camera: NDArray
    intrinsics: CameraIntrinsics

    @property
    def faces_camera(self) -> bool:
        """Whether the camera is on the open side of the top face."""
        return bool(np.dot(self.normal_camera, self.centre_camera) < 0.0)

    def plane_depth(self, u: NDArray, v: NDArray) -> NDArray:
        """Depth [m] of the opening's plane seen at pixels (u, v) (inf where parallel)."""
        denominator = self.intrinsics.rays(u, v) @ self.normal_camera
        with np.errstate(divide="ignore"):
            return np.where(
                np.abs(denominator) > 1e-12,
                np.dot(self.normal_camera, self.centre_camera) / denominator,
                np.inf,
            )


def hole_rim(T_camera_hole: Pose, radius: float, intrinsics: CameraIntrinsics) -> ProjectedRim:
    """Project the rim circle (`radius` [m] in the hole frame's xy plane) of a hole at
    T_camera_hole (optical frame) into the image."""
    angles = np.linspace(0.0, 2.0 * np.pi, RIM_POINTS, endpoint=False)
    circle = np.column_stack(
        (radius * np.cos(angles), radius * np.sin(angles), np.zeros_like(angles))
    )
    p = T_camera_hole.transform(circle)
    p[:, 2] = np.maximum(p[:, 2], 1e-6)
    polygon = intrinsics.project(p)
    normal = T_camera_hole.rotation_matrix[:, 2]
    return ProjectedRim(polygon, T_camera_hole.position.copy(), normal, intrinsics)


def label_hole(
    index: int, rim: ProjectedRim, depth_true: NDArray, min_visible: float
) -> tuple[Shape | None, float]:
    """The labelme shape of hole `index` and the visible fraction of its opening.

    A pixel of the opening is seen where nothing lies in front of the opening's plane
    (true depth ≥ plane depth − 1 mm, or nothing seen); the fraction is over the pixels of
    the projected opening, or its area where it leaves the image. Returns (None, fraction) below
    `min_visible` or for an opening of under 4 px.
    """
    height, width = depth_true.shape
    area = 0.5 * abs(
        float(
            np.dot(rim.polygon[:, 0], np.roll(rim.polygon[:, 1], 1))
            - np.dot(rim.polygon[:, 1], np.roll(rim.polygon[:, 0], 1))
        )
    )
    if not rim.faces_camera or area < 4.0:
        return None, 0.0
    inside = Shape(HOLE_LABEL, rim.polygon, group_id=index).mask(height, width)
    v, u = np.nonzero(inside)
    z = depth_true[v, u]
    seen = (z <= 0.0) | (z >= rim.plane_depth(u.astype(float), v.astype(float)) - 0.001)
    visible = np.zeros_like(inside)
    visible[v[seen], u[seen]] = True
    in_image = (
        rim.polygon.min() >= 0.0
        and np.all(rim.polygon[:, 0] <= width - 1)
        and np.all(rim.polygon[:, 1] <= height - 1)
    )
    whole = len(v) if in_image else max(area, len(v))
    fraction = float(np.count_nonzero(seen)) / max(whole, 1)
    if fraction < min_visible or np.count_nonzero(seen) < 4:
        return None, fraction
    polygon = rim.polygon if in_image and np.all(seen) else mask_polygon(visible)
    return Shape(HOLE_LABEL, polygon, group_id=index), fraction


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
    """Paint `count` flat markings (filled ellipses, some small and dark like holes, strokes
    and quadrilateral patches) onto the pixels `table` (H, W) bool of `color` (H, W, 3)
    uint8; returns a new image."""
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
    """The NNNNN_camera.json document of a synthetic frame (see the module docstring)."""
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


@dataclass(frozen=True)
class Augment:
    """Random changes of a training image and its masks.

    Attributes
    ----------
    crop : int or None
        Side [px] of a square crop (mostly around a hole; padded with black where the image
        is smaller); None keeps the whole image.
    scale : tuple of float
        Range of a random zoom factor (applied before cropping).
    flip : bool
        Mirror left-right half of the time.
    brightness, contrast, saturation : float
        Maximal relative change of each (uniform in ± this).
    hue_deg : float
        Maximal hue turn [deg].
    noise : float
        Maximal standard deviation of added Gaussian pixel noise [grey levels].
    blur : float
        Probability of a Gaussian blur (σ 0.3–1.0 px).
    """

    crop: int | None = 224
    scale: tuple[float, float] = (0.8, 1.3)
    flip: bool = True
    brightness: float = 0.3
    contrast: float = 0.3
    saturation: float = 0.4
    hue_deg: float = 15.0
    noise: float = 6.0
    blur: float = 0.3

    def apply(
        self, image: NDArray, masks: NDArray, rng: np.random.Generator
    ) -> tuple[NDArray, NDArray]:
        """Augmented (image (H', W', 3) uint8, masks (N', H', W') bool): instances cut to
        under 40 % of their area, or 6 px, are dropped."""
        zoom = rng.uniform(*self.scale)
        if abs(zoom - 1.0) > 1e-3:
            size = (round(image.shape[1] * zoom), round(image.shape[0] * zoom))
            image = cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)
            resized = np.zeros((len(masks), size[1], size[0]), dtype=bool)
            for k, mask in enumerate(masks):
                resized[k] = cv2.resize(mask.astype(np.float32), size) > 0.5
            masks = resized
        before = masks.sum(axis=(1, 2))
        if self.crop is not None:
            image, masks = _crop(image, masks, self.crop, rng)
        if self.flip and rng.random() < 0.5:
            image, masks = image[:, ::-1], masks[:, :, ::-1]
        after = masks.sum(axis=(1, 2))
        keep = (after >= 6) & (after >= 0.4 * np.maximum(before, 1))
        return self._photometric(np.ascontiguousarray(image), rng), np.ascontiguousarray(
            masks[keep]
        )

    def _photometric(self, image: NDArray, rng: np.random.Generator) -> NDArray:
        hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV_FULL).astype(np.float32)
        hsv[..., 0] = np.mod(hsv[..., 0] + rng.uniform(-1, 1) * self.hue_deg * 256 / 360, 256)
        hsv[..., 1] *= 1.0 + rng.uniform(-1, 1) * self.saturation
        image = cv2.cvtColor(np.clip(hsv, 0, 255).astype(np.uint8), cv2.COLOR_HSV2RGB_FULL)
        out = image.astype(np.float32)
        mean = out.mean()
        out = (out - mean) * (1.0 + rng.uniform(-1, 1) * self.contrast) + mean
        out *= 1.0 + rng.uniform(-1, 1) * self.brightness
        if rng.random() < self.blur:
            out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.3, 1.0))
        if self.noise > 0.0:
            out += rng.standard_normal(out.shape, dtype=np.float32) * rng.uniform(0, self.noise)
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _crop(
    image: NDArray, masks: NDArray, side: int, rng: np.random.Generator
) -> tuple[NDArray, NDArray]:
    """A side × side window, around a random instance 80 % of the time, else anywhere."""
    height, width = image.shape[:2]
    if len(masks) and rng.random() < 0.8:
        v, u = np.nonzero(masks[int(rng.integers(len(masks)))])
        cy, cx = v.mean(), u.mean()
        y0 = int(np.clip(cy - rng.uniform(0.1, 0.9) * side, 0, max(height - side, 0)))
        x0 = int(np.clip(cx - rng.uniform(0.1, 0.9) * side, 0, max(width - side, 0)))
    else:
        y0 = int(rng.integers(max(height - side, 0) + 1))
        x0 = int(rng.integers(max(width - side, 0) + 1))
    out = np.zeros((side, side, 3), dtype=np.uint8)
    cut = image[y0 : y0 + side, x0 : x0 + side]
    out[: cut.shape[0], : cut.shape[1]] = cut
    out_masks = np.zeros((len(masks), side, side), dtype=bool)
    out_masks[:, : cut.shape[0], : cut.shape[1]] = masks[:, y0 : y0 + side, x0 : x0 + side]
    return out, out_masks


def masks_to_boxes(masks: NDArray) -> NDArray:
    """Boxes (N, 4) [x0, y0, x1, y1] px of masks (N, H, W): pixel edges, x1 = last column
    + 1 (torchvision's convention for boxes from masks)."""
    boxes = np.zeros((len(masks), 4), dtype=np.float32)
    for k, mask in enumerate(masks):
        v, u = np.nonzero(mask)
        boxes[k] = (u.min(), v.min(), u.max() + 1, v.max() + 1)
    return boxes


def labelme_files(root: str | os.PathLike) -> list[Path]:
    """The labelme files of a folder, sorted: every ``*.json`` but ``dataset.json`` and
    ``*_camera.json``.

    Raises
    ------
    FileFormatError
        If the folder does not exist or holds none.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileFormatError(f"{root} is not a folder of labelme files")
    files = sorted(
        p
        for p in root.glob("*.json")
        if p.name != "dataset.json" and not p.name.endswith("_camera.json")
    )
    if not files:
        raise FileFormatError(f"{root} holds no labelme files (*.json)")
    return files


class HoleDataset(torch.utils.data.Dataset):
    """Hole instances of labelme folders (synthetic or real) as torchvision detection
    samples.

    Parameters
    ----------
    roots : sequence of str or Path
        Folders of labelme files with their images.
    augment : Augment, optional
        Random changes per sample (None: the images as they are).
    seed : int
        Seed of the augmentation's generator (draws in the order samples are read).

    Each item is (image (3, H, W) float32 in [0, 1], target) with target ``boxes`` (N, 4)
    float32 [x0, y0, x1, y1] px, ``labels`` (N,) int64 (1 = hole), ``masks`` (N, H, W)
    uint8 and ``hole_index`` (N,) int64 (group_id, −1 where missing).
    """

    def __init__(
        self,
        roots: Sequence[str | os.PathLike],
        augment: Augment | None = None,
        seed: int = 0,
    ) -> None:
        self.files = [f for root in roots for f in labelme_files(root)]
        self.augment = augment
        self._rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return len(self.files)

    def read(self, index: int) -> tuple[NDArray, NDArray, NDArray]:
        """The image (H, W, 3) uint8, masks (N, H, W) bool and hole indices (N,) of item
        `index`, without augmentation."""
        path = self.files[index]
        annotation = read_labelme(path)
        image = read_image(path, annotation)
        instances = annotation.instances()
        masks = np.zeros((len(instances), annotation.height, annotation.width), dtype=bool)
        for k, instance in enumerate(instances):
            masks[k] = instance.mask
        groups = np.array(
            [-1 if i.group_id is None else i.group_id for i in instances], dtype=np.int64
        )
        return image, masks, groups

    def __getitem__(self, index: int) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        image, masks, groups = self.read(index)
        if self.augment is not None:
            image, masks = self.augment.apply(image, masks, self._rng)
            groups = np.full(len(masks), -1, dtype=np.int64)
        target = {
            "boxes": torch.from_numpy(masks_to_boxes(masks)).reshape(-1, 4),
            "labels": torch.ones(len(masks), dtype=torch.int64),
            "masks": torch.from_numpy(masks.astype(np.uint8)),
            "hole_index": torch.from_numpy(groups),
        }
        return torch.from_numpy(image).permute(2, 0, 1).float().div_(255.0), target


def collate(batch: list) -> tuple[list, list]:
    """Batch detection samples as lists (torchvision's detection models take lists)."""
    images, targets = zip(*batch, strict=True)
    return list(images), list(targets)
