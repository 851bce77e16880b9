"""labelme JSON annotations: read, write and rasterise, without the labelme package.

A labelme file is a JSON object ``{"version", "flags", "shapes", "imagePath", "imageData",
"imageHeight", "imageWidth"}``; each shape is ``{"label", "points", "group_id",
"shape_type", "flags", "description"}``. hrca reads the shape types

- ``polygon``: three or more points [[x, y], ...];
- ``circle``: two points, the centre and a point on the circle;
- ``rectangle``: two opposite corners;

and writes polygons (holes appear as ellipses: a circle loses ~18 % IoU). Shapes of the same
label and the same integer ``group_id`` form one instance (labelme's convention); a shape
without ``group_id`` is an instance of its own. For holes, the label is ``hole`` and
``group_id`` is the hole's index along the bar (0, 1, 2 from the bar's −x end, as
`hrca.sim.scene.Scene.hole_poses`), or null where it is not known.

Coordinates: point (x, y) = (column, row) [px], integer values at pixel centres, (0, 0) the
centre of the top-left pixel (as OpenCV and camera.json). A pixel belongs to a shape when its
centre lies inside it. A shape that covers no pixel (entirely outside the image, of zero
area, or between pixel centres) is no instance: `read_labelme` logs a warning naming the
file and the shape.
"""

from __future__ import annotations

import base64
import binascii
import io
import logging
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from matplotlib.path import Path as MplPath
from numpy.typing import NDArray
from PIL import Image, UnidentifiedImageError

from hrca.errors import FileFormatError, InvalidInputError
from hrca.jsonfile import read_json_object, write_json

log = logging.getLogger(__name__)

#: The labelme version written into the files (the format of labelme 5).
LABELME_VERSION = "5.5.0"
#: The label of a hole opening.
HOLE_LABEL = "hole"
#: Largest imageWidth and imageHeight read [px] (an 8K frame; masks are H × W arrays).
MAX_SIDE = 8192
#: What PIL raises on a broken image file (a truncated or corrupt PNG raises SyntaxError,
#: EOFError or struct.error from its parsers), and base64's error.
_IMAGE_ERRORS = (
    OSError,
    SyntaxError,
    EOFError,
    struct.error,
    UnidentifiedImageError,
    Image.DecompressionBombError,
    binascii.Error,
    ValueError,
)
#: Shape types that become masks, and how many points each needs (None: at least three).
SHAPE_POINTS = {"polygon": None, "circle": 2, "rectangle": 2}


@dataclass(frozen=True, eq=False)
class Shape:
    """One labelme shape.

    Attributes
    ----------
    label : str
        What it is ("hole").
    points : (N, 2) float array
        (x, y) [px] (see the module docstring).
    shape_type : str
        "polygon", "circle" or "rectangle".
    group_id : int or None
        Instance group; for holes the hole index.
    """

    label: str
    points: NDArray
    shape_type: str = "polygon"
    group_id: int | None = None

    def __post_init__(self) -> None:
        points = np.asarray(self.points, dtype=float)
        needed = SHAPE_POINTS.get(self.shape_type, -1)
        if needed == -1:
            raise InvalidInputError(
                f"shape_type must be one of {sorted(SHAPE_POINTS)}, got {self.shape_type!r}"
            )
        if points.ndim != 2 or points.shape[1] != 2 or not np.all(np.isfinite(points)):
            raise InvalidInputError(f"points must be finite (N, 2) [x, y], got {points.tolist()}")
        if (needed is None and len(points) < 3) or (needed is not None and len(points) != needed):
            expected = "at least 3" if needed is None else str(needed)
            raise InvalidInputError(
                f"a {self.shape_type} needs {expected} points, got {len(points)}"
            )
        if self.group_id is not None and (
            isinstance(self.group_id, bool) or not isinstance(self.group_id, int)
        ):
            raise InvalidInputError(f"group_id must be an integer or None, got {self.group_id!r}")
        object.__setattr__(self, "points", points)

    def mask(self, height: int, width: int) -> NDArray:
        """(height, width) bool: the pixels whose centres lie inside the shape."""
        p = self.points
        if self.shape_type == "circle":
            centre, radius = p[0], float(np.linalg.norm(p[1] - p[0]))
            lower, upper = centre - radius, centre + radius
        else:
            lower, upper = p.min(axis=0), p.max(axis=0)
        mask = np.zeros((height, width), dtype=bool)
        x0, y0 = np.maximum(np.ceil(lower), 0).astype(int)
        x1, y1 = np.minimum(np.floor(upper), [width - 1, height - 1]).astype(int)
        if x1 < x0 or y1 < y0:
            return mask
        y, x = np.mgrid[y0 : y1 + 1, x0 : x1 + 1].astype(float)
        if self.shape_type == "circle":
            inside = np.square(x - centre[0]) + np.square(y - centre[1]) <= radius**2
        elif self.shape_type == "rectangle":
            inside = np.ones(x.shape, dtype=bool)
        else:
            path = MplPath(p)
            inside = path.contains_points(np.column_stack((x.ravel(), y.ravel()))).reshape(x.shape)
        mask[y0 : y1 + 1, x0 : x1 + 1] = inside
        return mask

    def to_dict(self) -> dict[str, Any]:
        """The labelme form of the shape."""
        return {
            "label": self.label,
            "points": [[float(x), float(y)] for x, y in self.points],
            "group_id": self.group_id,
            "description": "",
            "shape_type": self.shape_type,
            "flags": {},
            "mask": None,
        }


@dataclass(frozen=True, eq=False)
class Instance:
    """One annotated object: label, group_id (the hole index for holes) and its mask
    (H, W) bool."""

    label: str
    group_id: int | None
    mask: NDArray


@dataclass(frozen=True, eq=False)
class Annotation:
    """The content of one labelme file.

    Attributes
    ----------
    image_path : str
        The image, relative to the JSON file's folder (as labelme writes it).
    width, height : int
        Image size [px].
    shapes : tuple of Shape
        The shapes, in file order.
    image_data : str or None
        The image embedded as base64 (labelme's ``imageData``), if the file has it.
    """

    image_path: str
    width: int
    height: int
    shapes: tuple[Shape, ...] = ()
    image_data: str | None = None

    def instances(self, labels: tuple[str, ...] = (HOLE_LABEL,)) -> list[Instance]:
        """The instances whose label is in `labels`, each the union of its shapes, ordered by
        first appearance; instances with an empty mask (all outside the image) are left out."""
        groups: dict[tuple[str, int | None, int], list[Shape]] = {}
        for k, shape in enumerate(self.shapes):
            if shape.label not in labels:
                continue
            key = (shape.label, shape.group_id, -1 if shape.group_id is not None else k)
            groups.setdefault(key, []).append(shape)
        instances = []
        for (label, group_id, _), shapes in groups.items():
            mask = np.zeros((self.height, self.width), dtype=bool)
            for shape in shapes:
                mask |= shape.mask(self.height, self.width)
            if mask.any():
                instances.append(Instance(label, group_id, mask))
        return instances

    def to_dict(self) -> dict[str, Any]:
        """The labelme JSON document."""
        return {
            "version": LABELME_VERSION,
            "flags": {},
            "shapes": [shape.to_dict() for shape in self.shapes],
            "imagePath": self.image_path,
            "imageData": self.image_data,
            "imageHeight": self.height,
            "imageWidth": self.width,
        }


def write_labelme(path: str | os.PathLike, annotation: Annotation) -> None:
    """Write `annotation` as a labelme JSON file at `path` (atomic)."""
    write_json(path, annotation.to_dict())


def read_labelme(path: str | os.PathLike) -> Annotation:
    """Read a labelme JSON file.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    FileFormatError
        If it is not JSON, lacks a field, or a shape is broken (the message names the file
        and the shape).
    """
    path = Path(path)
    document = read_json_object(path)
    for name in ("shapes", "imagePath", "imageHeight", "imageWidth"):
        if name not in document:
            raise FileFormatError(f"{path} is not a labelme file: no field {name!r}")
    width, height = document["imageWidth"], document["imageHeight"]
    for name, value in (("imageWidth", width), ("imageHeight", height)):
        if isinstance(value, bool) or not isinstance(value, int) or not 0 < value <= MAX_SIDE:
            raise FileFormatError(
                f"{path}: {name} must be an integer in [1, {MAX_SIDE}] [px], got {value!r}"
            )
    if not isinstance(document["shapes"], list):
        raise FileFormatError(f"{path}: shapes must be a list")
    image_data = document.get("imageData")
    if image_data is not None and not isinstance(image_data, str):
        raise FileFormatError(f"{path}: imageData must be a base64 string or null")
    shapes = tuple(_shape(path, k, item) for k, item in enumerate(document["shapes"]))
    for k, shape in enumerate(shapes):
        reason = _covers_nothing(shape, width, height)
        if reason is not None:
            log.warning("%s: shape %d (%r) %s: it is left out", path, k, shape.label, reason)
    return Annotation(str(document["imagePath"]), width, height, shapes, image_data)


def _covers_nothing(shape: Shape, width: int, height: int) -> str | None:
    """Why `shape` covers no pixel of a width × height image; None if it covers one."""
    if shape.mask(height, width).any():
        return None
    p = shape.points
    if shape.shape_type == "circle":
        radius = float(np.linalg.norm(p[1] - p[0]))
        area, lower, upper = np.pi * radius**2, p[0] - radius, p[0] + radius
    else:
        x, y = p[:, 0], p[:, 1]
        area = (
            abs(float(np.prod(p[1] - p[0])))
            if shape.shape_type == "rectangle"
            else abs(float(x @ np.roll(y, 1) - y @ np.roll(x, 1))) / 2.0
        )
        lower, upper = p.min(axis=0), p.max(axis=0)
    if area == 0.0:
        return "has zero area"
    if np.any(upper < -0.5) or np.any(lower > np.array([width, height]) - 0.5):
        return f"lies entirely outside the {width} × {height} px image"
    return "covers no pixel centre"


def _shape(path: Path, index: int, item: Any) -> Shape:
    if not isinstance(item, dict):
        raise FileFormatError(f"{path}: shape {index} is not a JSON object")
    try:
        return Shape(
            label=str(item["label"]),
            points=np.asarray(item["points"], dtype=float),
            shape_type=item.get("shape_type") or "polygon",
            group_id=item.get("group_id"),
        )
    except KeyError as error:
        raise FileFormatError(f"{path}: shape {index} has no field {error}") from error
    except (InvalidInputError, ValueError, TypeError) as error:
        label = item.get("label", "?")
        raise FileFormatError(f"{path}: shape {index} ({label!r}): {error}") from error


def read_image(path: str | os.PathLike, annotation: Annotation) -> NDArray:
    """The image (H, W, 3) uint8 RGB of the labelme file at `path`: ``imagePath`` next to it,
    else the embedded ``imageData``.

    Raises
    ------
    FileFormatError
        If there is no image, it cannot be decoded, or its size differs from
        imageWidth × imageHeight (checked before its pixels are decoded).
    """
    path = Path(path)
    image_file = path.parent / annotation.image_path
    try:
        if image_file.is_file():
            source, opened = str(image_file), image_file
        elif annotation.image_data is not None:
            source = f"the imageData of {path}"
            opened = io.BytesIO(base64.b64decode(annotation.image_data, validate=True))
        else:
            raise FileFormatError(
                f"{path}: image {image_file} does not exist and the file has no imageData"
            )
        with Image.open(opened) as image:
            if image.size != (annotation.width, annotation.height):
                raise FileFormatError(
                    f"{path}: imageWidth × imageHeight is {annotation.width} × "
                    f"{annotation.height}, but {source} is {image.size[0]} × {image.size[1]} px"
                )
            rgb = np.array(image.convert("RGB"))
    except _IMAGE_ERRORS as error:
        if isinstance(error, FileFormatError):
            raise
        raise FileFormatError(f"{path}: cannot decode the image: {error!r}") from error
    return rgb


def mask_polygon(mask: NDArray, upsample: int = 8) -> NDArray:
    """A polygon (N, 2) [x, y] px around the largest region of `mask` (H, W) bool, traced
    along pixel edges (at 1/`upsample` px), so that rasterising it gives the mask back."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        raise InvalidInputError("the mask is empty")
    big = np.kron(mask.astype(np.uint8), np.ones((upsample, upsample), dtype=np.uint8))
    contours, _ = cv2.findContours(big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    contour = max(contours, key=cv2.contourArea)[:, 0, :].astype(float)
    return (contour + 0.5) / upsample - 0.5
