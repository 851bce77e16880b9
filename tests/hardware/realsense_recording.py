"""Synthetic frames for the RealSense recording tests; `record` (the library's writer,
`hrca.cell.twin.realsense_recording`) writes them to a recording."""

import numpy as np

from hrca.cell.twin.realsense_recording import DEPTH_UNITS, HEIGHT, WIDTH, record

__all__ = ["CX", "CY", "DEPTH_UNITS", "FX", "FY", "record", "synthetic_frames"]

FX, FY, CX, CY = 600.0, 605.0, 321.5, 239.5


def synthetic_frames(n: int) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """n (colour (H, W, 3) uint8 RGB, depth (H, W) uint16 [depth units], time [ms])."""
    frames = []
    for i in range(n):
        colour = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
        colour[..., 0] = 40 * (i + 1)
        colour[100:200, 150 + 20 * i : 250 + 20 * i, 1] = 200
        colour[300:, :, 2] = 90
        depth = np.full((HEIGHT, WIDTH), 600 + 50 * i, np.uint16)
        depth[:, :40] = 0  # invalid
        depth[200:280, 300:380] = 450 + 50 * i  # a nearer box
        frames.append((colour, depth, 1000.0 + i * 1000.0 / 30.0))
    return frames
