"""The hole detectors the task and the experiments use, one call per RGB-D frame: the learned
pipeline (Mask R-CNN masks → `localize_holes`) and the classical baseline (OpenCV openings →
the same 3-D step). Both fit the holes of the bar jointly to its geometry by default
(`CELL_BAR`, `hrca.vision.bar_fit`; docs/localization.md has the measurements); a prior
without the hole radius, e.g. `BarPrior()`, leaves each hole on its own."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from hrca.devices import RGBDFrame
from hrca.errors import InvalidInputError
from hrca.vision.classical import ClassicalSettings, detect_holes
from hrca.vision.detections import BarPrior, HoleDetections, LocalizeSettings
from hrca.vision.localize import check_depth, localize_holes
from hrca.vision.roi import Region, RegionSettings, region_from_depth

DETECTORS = ("learned", "classical")

#: The cell's bar from its drawing (the twin's `hrca.sim.scene.BarGeometry`): 3 holes 60 mm
#: apart along base +x, radius 4.25 mm (an 8 mm bolt with 0.5 mm clearance).
CELL_BAR = BarPrior(n_holes=3, hole_spacing=0.060, hole_radius=0.00425)

#: The fast path's proposal counts (`hrca.vision.model.limit_proposals`; the bar has 3 holes).
#: The mask head runs only on detections the detector keeps (score ≥ 0.5).
FAST_PROPOSALS = {"pre_nms": 100, "post_nms": 30, "detections": 10, "min_score": 0.5}

#: What the task and the experiments call a detector: one RGB-D frame in, the holes found in it
#: (each with its pose in the base frame where the frame has extrinsics) out.
Detector = Callable[[RGBDFrame], HoleDetections]


@dataclass
class LearnedHoleDetector:
    """Mask R-CNN masks scored ≥ `score_threshold`, then the 3-D fit of each and of the bar.

    Parameters
    ----------
    model : object
        A torchvision MaskRCNN (e.g. `hrca.vision.model.shipped_model().model`).
    score_threshold : float
        Masks scored lower are dropped.
    localize : LocalizeSettings, optional
        The 3-D fit's settings (default: `LocalizeSettings()`).
    prior : BarPrior, optional
        The bar (default: `CELL_BAR`, fitted jointly; None: `BarPrior()`, each hole alone).
    region : RegionSettings, optional
        Where given, the model sees only the region of what stands above the table
        (`hrca.vision.roi.region_from_depth`; the whole frame where the frame has no
        extrinsics or nothing stands above the table); None: the whole frame.
    """

    model: object
    score_threshold: float = 0.5
    localize: LocalizeSettings | None = None
    prior: BarPrior | None = CELL_BAR
    region: RegionSettings | None = None

    def __call__(self, frame: RGBDFrame) -> HoleDetections:
        return self.detect(frame, self.region_of(frame))

    def region_of(self, frame: RGBDFrame) -> Region | None:
        """The region the model sees in `frame` (None: all of it)."""
        if self.region is None or frame.T_base_camera is None:
            return None
        depth = check_depth(frame.depth, frame.intrinsics)
        return region_from_depth(depth, frame.intrinsics, frame.T_base_camera, self.region)

    def detect(self, frame: RGBDFrame, region: Region | None = None) -> HoleDetections:
        """The holes of `frame`, the model seeing only `region` (None: the whole frame)."""
        from hrca.vision.model import detect

        found = detect(self.model, frame.color, self.score_threshold, region)
        masks = [d.mask for d in found]
        return localize_holes(
            masks, frame.depth, frame.intrinsics, frame.T_base_camera, self.localize, self.prior
        )


@dataclass
class ClassicalHoleDetector:
    """The OpenCV baseline (`hrca.vision.classical.detect_holes`).

    Parameters
    ----------
    settings : ClassicalSettings, optional
        Of `hrca.vision.classical.find_openings` (default: `ClassicalSettings()`).
    localize : LocalizeSettings, optional
        The 3-D fit's settings (default: `LocalizeSettings()`).
    prior : BarPrior, optional
        The bar (default: `CELL_BAR`, fitted jointly; None: `BarPrior()`, each hole alone).
    """

    settings: ClassicalSettings | None = None
    localize: LocalizeSettings | None = None
    prior: BarPrior | None = CELL_BAR

    def __call__(self, frame: RGBDFrame) -> HoleDetections:
        return detect_holes(frame, self.settings, self.localize, self.prior)


def make_detector(
    kind: str, joint_fit: bool = True, fast: bool = True
) -> LearnedHoleDetector | ClassicalHoleDetector:
    """The detector named `kind` ("learned": the shipped model; "classical").

    Parameters
    ----------
    kind : str
        One of `DETECTORS`.
    joint_fit : bool
        Fit the holes jointly to the cell's bar (`CELL_BAR`); False: each hole on its own
        (`BarPrior()`).
    fast : bool
        The learned detector's fast path: the model sees only the region above the table
        (`RegionSettings()`), keeps fewer proposals (`FAST_PROPOSALS`) and has its batch
        norms folded into its convolutions (`fuse_batch_norms`; docs/vision.md, "Speed",
        has what each gives): the default, at the whole frame's recall and IoU in half the
        time or less; False: the whole frame as the model was trained. The classical detector
        ignores it.

    Raises
    ------
    InvalidInputError
        If `kind` is not one of `DETECTORS`.
    """
    prior = CELL_BAR if joint_fit else BarPrior()
    if kind == "learned":
        from hrca.vision.model import fuse_batch_norms, limit_proposals, shipped_model

        model = shipped_model().model
        if not fast:
            return LearnedHoleDetector(model, prior=prior)
        limit_proposals(model, **FAST_PROPOSALS)
        fuse_batch_norms(model)
        return LearnedHoleDetector(model, prior=prior, region=RegionSettings())
    if kind == "classical":
        return ClassicalHoleDetector(prior=prior)
    raise InvalidInputError(f"detector must be one of {DETECTORS}, got {kind!r}")
