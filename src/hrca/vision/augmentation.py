"""Random changes of a training image and its instance masks (`Augment`): zoom, a square
crop mostly around a hole, a mirror, and photometric changes (hue, saturation, contrast,
brightness, blur, pixel noise). Images are (H, W, 3) uint8 RGB, masks (N, H, W) bool.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Augment:
    """Random changes of a training image and its masks.

    Parameters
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
        """Change an image and its masks at random.

        Parameters
        ----------
        image : (H, W, 3) uint8 array
            RGB image.
        masks : (N, H, W) bool array
            Its instance masks.
        rng : numpy.random.Generator
            Source of the changes.

        Returns
        -------
        image : (H', W', 3) uint8 array
        masks : (N', H', W') bool array
            The instances left: those cut to under 40 % of their area, or under 6 px, are
            dropped.
        """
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
        """Hue, saturation, contrast, brightness, blur and noise changes of an image."""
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
