"""Holes tracked between detections: a fresh detection now and then (a keyframe), and a
cheap update of every hole's pose in each frame between.

From the keyframe the tracker keeps, per hole, the pixel where its centre projects and a
grey-level template around it (the opening and ``template_margin_px`` of the bar's face
about its rim). In a new frame, per hole:

1. the template is matched (normalised cross-correlation, `cv2.matchTemplate`) in a window
   of ``search_px`` around where the hole is expected (where it was last seen, moved on by
   its last shift; a hole not followed moves with the median shift of those that were);
   the peak is refined to a sub-pixel shift by a parabola through it and its neighbours,
   along u and along v. A peak below
   ``min_match`` loses the hole, and so does a window cut by the frame's edge by more than
   the template can spare;
2. the centre's pixel moves by that shift (the keyframe's centre pixel plus the shift: no
   drift from frame to frame);
3. the top face around it is fitted as a plane from this frame's depth (`fit_plane` on the
   ring of pixels ``ring_gap_px`` … ``ring_gap_px + ring_width_px`` outside the rim's
   circle of the keyframe's radius, as `hrca.vision.localize` does around a mask), and the
   centre is where the view ray through the centre's pixel meets it; the axis is its
   normal;
4. the holes are fitted jointly to the bar (`hrca.vision.bar_fit.fit_bar`) with the
   keyframe's numbering.

The track is lost, and the next call detects afresh, when fewer than ``min_holes`` holes
are tracked or the joint fit finds them inconsistent with the bar; a fresh detection is
also made every ``redetect_every`` frames, and in the frame after one in which a hole of the
keyframe was not followed. Frames: the camera's optical frame (x right, y
down, z forward), the base frame from the frame's extrinsics. Units: m, px.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from hrca.devices import RGBDFrame
from hrca.errors import InvalidInputError
from hrca.validation import float_in, positive_int
from hrca.vision.bar_fit import fit_bar
from hrca.vision.detections import (
    BarPrior,
    HoleDetections,
    HoleEstimate,
    HoleNotFound,
    LocalizeSettings,
)
from hrca.vision.fitting import fit_plane, rays_onto_plane
from hrca.vision.localize import check_depth, hole_frame
from hrca.vision.pipeline import CELL_BAR, Detector


@dataclass(frozen=True)
class TrackerSettings:
    """How `HoleTracker` follows the holes (see the module docstring).

    Attributes
    ----------
    search_px : int
        How far from where a hole is expected a hole is looked for [px] (expected: where
        it was last seen, moved on by its last frame-to-frame shift).
    template_margin_px : int
        The bar's face around the rim in the template [px].
    min_match : float
        Normalised cross-correlation below which a hole is lost, in (0, 1].
    redetect_every : int
        A fresh detection after this many frames (1: every frame).
    min_holes : int
        Fewer holes tracked lose the track.
    """

    search_px: int = 40
    template_margin_px: int = 6
    min_match: float = 0.7
    redetect_every: int = 10
    min_holes: int = 2

    def __post_init__(self) -> None:
        for name in ("search_px", "template_margin_px", "redetect_every", "min_holes"):
            positive_int(name, getattr(self, name))
        float_in("min_match", self.min_match, 0.0, 1.0, low_open=True)


@dataclass(frozen=True)
class TrackUpdate:
    """What the tracker made of one frame.

    Parameters
    ----------
    detections : HoleDetections
        The holes (tracked, or freshly detected where `detected`).
    detected : bool
        A fresh detection made them (the frame is a keyframe).
    lost : bool
        The track was lost in this frame (`reason` says why; the next frame is detected).
    reason : str
        Why the track was lost, or why this frame was detected ("" for a tracked frame).
    matches : dict of int to float
        Each tracked hole's template correlation, by index (empty for a keyframe).
    """

    detections: HoleDetections
    detected: bool
    lost: bool = False
    reason: str = ""
    matches: dict[int, float] = field(default_factory=dict)


@dataclass(frozen=True)
class _Keyframe:
    """What the tracker keeps of a detection: per hole index, the template (2h+1, 2h+1)
    float32, its half-size h [px], the centre's pixel (2,) in the keyframe, the radius [m],
    the hole's x axis in the camera frame (3,)."""

    templates: dict[int, NDArray]
    half: dict[int, int]
    centres: dict[int, NDArray]
    radii: dict[int, float]
    along: dict[int, NDArray]


class HoleTracker:
    """Holes of the bar, detected every few frames and tracked in between.

    Parameters
    ----------
    detector : Detector
        Makes the keyframes (e.g. `hrca.vision.pipeline.make_detector("learned")`).
    prior : BarPrior
        The bar (default `CELL_BAR`); its hole radius is needed for the joint fit.
    settings : TrackerSettings, optional
        Default `TrackerSettings()`.
    localize : LocalizeSettings, optional
        The ring, plane and joint-fit tolerances (default `LocalizeSettings()`).

    Call it with each frame: it detects where it must (no track yet, the track lost, or
    ``redetect_every`` frames since the last detection) and tracks otherwise.
    """

    def __init__(
        self,
        detector: Detector,
        prior: BarPrior = CELL_BAR,
        settings: TrackerSettings | None = None,
        localize: LocalizeSettings | None = None,
    ) -> None:
        if prior.hole_radius is None:
            raise InvalidInputError("the tracker needs the bar's hole radius (BarPrior)")
        self.detector = detector
        self.prior = prior
        self.settings = settings or TrackerSettings()
        self.localize = localize or LocalizeSettings()
        self._key: _Keyframe | None = None
        self._last: dict[int, NDArray] = {}  # where each hole was last seen [px]
        self._step: dict[int, NDArray] = {}  # its last frame-to-frame shift [px]
        self._since = 0
        self._missed = False

    @property
    def tracking(self) -> bool:
        """Whether there is a track to follow (the next call need not detect)."""
        return self._key is not None

    def reset(self) -> None:
        """Forget the track: the next call detects."""
        self._key, self._last, self._step, self._since, self._missed = None, {}, {}, 0, False

    def __call__(self, frame: RGBDFrame) -> TrackUpdate:
        """The holes of `frame`: detected, or tracked from the last keyframe."""
        if self._key is None:
            return self.detect(frame, "no track")
        if self._since >= self.settings.redetect_every:
            return self.detect(frame, f"{self._since} frames since the last detection")
        if self._missed:
            return self.detect(frame, "a hole was not followed in the last frame")
        return self.track(frame)

    def detect(self, frame: RGBDFrame, reason: str = "asked") -> TrackUpdate:
        """A fresh detection of `frame`, which becomes the keyframe where it gives a track:
        the holes numbered for certain (``HoleDetections.numbered``), `min_holes` of them
        or more, in a frame with extrinsics."""
        detections = self.detector(frame)
        self._since = 0
        key = self._keyframe(frame, detections)
        if key is None:
            self.reset()
            return TrackUpdate(detections, True, True, f"{reason}; the detection gives no track")
        self._key, self._missed = key, False
        self._last = {i: c.copy() for i, c in key.centres.items()}
        self._step = {i: np.zeros(2) for i in key.centres}
        return TrackUpdate(detections, True, False, reason)

    def track(self, frame: RGBDFrame) -> TrackUpdate:
        """The holes of `frame` tracked from the keyframe (no detection); lost (and the
        track reset) where fewer than `min_holes` are followed or they do not fit the bar.

        Raises
        ------
        InvalidInputError
            If there is no track (call `detect` or the tracker itself first), or the frame's
            depth is malformed.
        """
        key = self._key
        if key is None:
            raise InvalidInputError("no track to follow: detect a keyframe first")
        self._since += 1
        depth = check_depth(frame.depth, frame.intrinsics)
        grey = _grey(frame.color)
        holes, misses, matches, seen = [], [], {}, {}
        for index in sorted(key.templates):
            found = self._follow(index, key, grey, depth, frame)
            if isinstance(found, HoleNotFound):
                misses.append(found)
                continue
            hole, score, seen[index] = found
            holes.append(hole)
            matches[index] = score
        self._missed = bool(misses)
        if seen:
            steps = {i: p - self._last[i] for i, p in seen.items()}
            common = np.median(np.array(list(steps.values())), axis=0)
            for index in key.templates:
                self._step[index] = steps.get(index, common)
                self._last[index] = seen.get(index, self._last[index] + common)
        if len(holes) < self.settings.min_holes:
            return self._lose(holes, misses, matches, f"{len(holes)} holes followed")
        bar = fit_bar(holes, self.prior, self.localize)
        if not bar.consistent:
            return self._lose(holes, misses, matches, "the holes followed do not fit the bar")
        holes = [fitted.hole for fitted in bar.holes]
        numbered = {h.index for h in holes} == set(range(self.prior.n_holes))
        detections = HoleDetections(tuple(holes), tuple(misses), numbered, bar)
        return TrackUpdate(detections, False, False, "", matches)

    def _lose(self, holes: list, misses: list, matches: dict, reason: str) -> TrackUpdate:
        self.reset()
        detections = HoleDetections(tuple(holes), tuple(misses), False)
        return TrackUpdate(detections, False, True, f"lost: {reason}", matches)

    def _keyframe(self, frame: RGBDFrame, detections: HoleDetections) -> _Keyframe | None:
        if not detections.numbered or frame.T_base_camera is None:
            return None  # indices not certain, or no base frame: nothing to carry on
        holes = {i: h for i, h in detections.by_index().items() if h.T_camera_hole is not None}
        if len(holes) < self.settings.min_holes:
            return None
        grey = _grey(frame.color)
        k = frame.intrinsics
        templates, half, centres, radii, along = {}, {}, {}, {}, {}
        for index, hole in holes.items():
            centre = hole.T_camera_hole.position
            pixel = k.project(centre)
            h = int(np.ceil(hole.radius * k.fx / centre[2])) + self.settings.template_margin_px
            u, v = (int(x) for x in np.rint(pixel))
            if not (h <= u < k.width - h and h <= v < k.height - h):
                continue  # too near the edge for a whole template
            templates[index] = grey[v - h : v + h + 1, u - h : u + h + 1].copy()
            half[index], centres[index] = h, pixel
            radii[index] = float(hole.radius)
            along[index] = hole.T_camera_hole.rotation_matrix[:, 0].copy()
        if len(templates) < self.settings.min_holes:
            return None
        return _Keyframe(templates, half, centres, radii, along)

    def _follow(
        self, index: int, key: _Keyframe, grey: NDArray, depth: NDArray, frame: RGBDFrame
    ) -> tuple[HoleEstimate, float, NDArray] | HoleNotFound:
        """Hole `index` in this frame: its estimate, template correlation and centre pixel."""
        template, h = key.templates[index], key.half[index]
        expected = self._last[index] + self._step[index]
        matched = _match(template, grey, expected, h, self.settings.search_px)
        if isinstance(matched, str):
            return HoleNotFound(f"hole {index}: {matched}", 0, index)
        top_left, score = matched
        if score < self.settings.min_match:
            return HoleNotFound(
                f"hole {index}: template match {score:.2f} < {self.settings.min_match}", 0, index
            )
        key_top_left = np.rint(key.centres[index]) - h
        pixel = key.centres[index] + (top_left - key_top_left)
        hole = self._hole_at(index, pixel, key, depth, frame)
        if isinstance(hole, str):
            return HoleNotFound(f"hole {index}: {hole}", 0, index)
        return replace(hole, confidence=float(hole.confidence * score)), score, pixel

    def _hole_at(
        self, index: int, pixel: NDArray, key: _Keyframe, depth: NDArray, frame: RGBDFrame
    ) -> HoleEstimate | str:
        """The hole whose centre is seen at `pixel` (u, v) [px], on the plane of the ring
        around it; a reason where there is none."""
        k, s = frame.intrinsics, self.localize
        ray = k.rays(pixel[0], pixel[1])
        r_px = key.radii[index] * k.fx / self._depth_guess(pixel, depth, key, index)
        inner, outer = r_px + s.ring_gap_px, r_px + s.ring_gap_px + s.ring_width_px
        reach = int(np.ceil(outer)) + 1
        u0, v0 = int(np.floor(pixel[0])) - reach, int(np.floor(pixel[1])) - reach
        u1, v1 = u0 + 2 * reach + 2, v0 + 2 * reach + 2
        if u0 < 0 or v0 < 0 or u1 > k.width or v1 > k.height:
            return "the ring around it leaves the frame"
        vv, uu = np.mgrid[v0:v1, u0:u1]
        distance = np.hypot(uu - pixel[0], vv - pixel[1])
        z = depth[v0:v1, u0:u1]
        ring = (distance > inner) & (distance <= outer) & (z > 0.0)
        if np.count_nonzero(ring) < s.min_ring_points:
            return f"no valid depth around it ({np.count_nonzero(ring)} ring pixels)"
        u, v = uu[ring], vv[ring]
        points = k.rays(u, v) * z[ring][:, None]
        plane = fit_plane(points, np.arctan2(v - pixel[1], u - pixel[0]), s.plane_threshold)
        if plane is None or plane.fraction < s.min_inlier_fraction:
            return "no plane around it"
        centre = rays_onto_plane(ray[None], plane)
        if centre is None:
            return "the plane around it is seen edge-on"
        T_camera_hole = hole_frame(centre[0], plane.normal, key.along[index])
        T_base = frame.T_base_camera
        return HoleEstimate(
            T_camera_hole=T_camera_hole,
            T_base_hole=None if T_base is None else T_base @ T_camera_hole,
            radius=key.radii[index],
            rms_residual=0.0,
            n_points=int(np.count_nonzero(ring)),
            plane_rms=plane.rms,
            plane_inliers=plane.inliers,
            confidence=float(plane.fraction),
            mask_pixels=0,
            mask_index=index,
            index=index,
        )

    @staticmethod
    def _depth_guess(pixel: NDArray, depth: NDArray, key: _Keyframe, index: int) -> float:
        """The depth of the bar's face near `pixel` [m]: the median valid depth of the
        template's footprint there (the keyframe's radius needs it in pixels)."""
        h = key.half[index]
        u, v = (int(x) for x in np.rint(pixel))
        patch = depth[max(v - h, 0) : v + h + 1, max(u - h, 0) : u + h + 1]
        valid = patch[patch > 0.0]
        return float(np.median(valid)) if len(valid) else 1.0


def _grey(color: NDArray) -> NDArray:
    """Grey levels (H, W) float32 of an RGB image (H, W, 3) uint8."""
    return cv2.cvtColor(np.ascontiguousarray(color), cv2.COLOR_RGB2GRAY).astype(np.float32)


def _match(
    template: NDArray, grey: NDArray, near: NDArray, half: int, search: int
) -> tuple[NDArray, float] | str:
    """Where `template` (2 half + 1 square) best matches `grey` within `search` px of the
    pixel `near` (u, v): its top-left corner (u, v) [px, sub-pixel] and the correlation; a
    reason where the search window leaves the frame."""
    height, width = grey.shape
    u, v = (int(x) for x in np.rint(near))
    u0, v0 = u - half - search, v - half - search
    u1, v1 = u + half + search + 1, v + half + search + 1
    u0c, v0c, u1c, v1c = max(u0, 0), max(v0, 0), min(u1, width), min(v1, height)
    size = template.shape[0]
    if u1c - u0c < size + 2 or v1c - v0c < size + 2:
        return "it left the frame"
    scores = cv2.matchTemplate(grey[v0c:v1c, u0c:u1c], template, cv2.TM_CCOEFF_NORMED)
    _, best, _, (x, y) = cv2.minMaxLoc(scores)
    if not (0 < x < scores.shape[1] - 1 and 0 < y < scores.shape[0] - 1):
        return "its best match is at the search window's edge"
    dx = _vertex(scores[y, x - 1], scores[y, x], scores[y, x + 1])
    dy = _vertex(scores[y - 1, x], scores[y, x], scores[y + 1, x])
    return np.array([u0c + x + dx, v0c + y + dy]), float(best)


def _vertex(left: float, centre: float, right: float) -> float:
    """Offset in [−½, ½] of the vertex of the parabola through (−1, left), (0, centre),
    (1, right) from 0."""
    curvature = left - 2.0 * centre + right
    if curvature >= 0.0:
        return 0.0
    return float(np.clip(0.5 * (left - right) / curvature, -0.5, 0.5))
