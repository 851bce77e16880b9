"""The hole detectors the task and the experiments use, one call per RGB-D frame: the learned
pipeline (Mask R-CNN masks → `localize_holes`) and the classical baseline (OpenCV openings →
the same 3-D step)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from hrca.devices import RGBDFrame
from hrca.errors import InvalidInputError
from hrca.vision.classical import ClassicalSettings, detect_holes
from hrca.vision.detections import BarPrior, HoleDetections, LocalizeSettings
from hrca.vision.localize import localize_holes

DETECTORS = ("learned", "classical")

#: What the task and the experiments call a detector: one RGB-D frame in, the holes found in it
#: (each with its pose in the base frame where the frame has extrinsics) out.
Detector = Callable[[RGBDFrame], HoleDetections]


@dataclass
class LearnedHoleDetector:
    """Mask R-CNN masks scored ≥ `score_threshold`, then the 3-D fit of each.

    model: a torchvision MaskRCNN (e.g. `hrca.vision.model.shipped_model().model`).
    """

    model: object
    score_threshold: float = 0.5
    localize: LocalizeSettings | None = None
    prior: BarPrior | None = None

    def __call__(self, frame: RGBDFrame) -> HoleDetections:
        from hrca.vision.model import detect

        masks = [d.mask for d in detect(self.model, frame.color, self.score_threshold)]
        return localize_holes(
            masks, frame.depth, frame.intrinsics, frame.T_base_camera, self.localize, self.prior
        )


@dataclass
class ClassicalHoleDetector:
    """The OpenCV baseline (`hrca.vision.classical.detect_holes`)."""

    settings: ClassicalSettings | None = None
    localize: LocalizeSettings | None = None
    prior: BarPrior | None = None

    def __call__(self, frame: RGBDFrame) -> HoleDetections:
        return detect_holes(frame, self.settings, self.localize, self.prior)


def make_detector(kind: str) -> LearnedHoleDetector | ClassicalHoleDetector:
    """The detector named `kind` ("learned": the shipped model; "classical")."""
    if kind == "learned":
        from hrca.vision.model import shipped_model

        return LearnedHoleDetector(shipped_model().model)
    if kind == "classical":
        return ClassicalHoleDetector()
    raise InvalidInputError(f"detector must be one of {DETECTORS}, got {kind!r}")
