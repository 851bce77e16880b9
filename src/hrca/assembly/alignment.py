"""Several demonstrations of one movement, time-aligned and averaged: the mean path a skill is
fitted to, and how far the demonstrations spread about it.

Each path (times, positions, quaternions, in one frame: the hole's) is resampled to
`SAMPLES` points evenly in time, then aligned to the path of median duration by dynamic time
warping (DTW) on the distance between poses: position [m] plus `ANGLE_WEIGHT` [m/rad] × the
rotation angle. The mean at each point of the reference is the average of the poses matched
to it (positions averaged, quaternions sign-aligned, averaged and normalised); the mean
path's duration is the mean duration. The spread is the RMS distance of the aligned
demonstrations from the mean, at each point.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.dmp.resampling import resample, resample_quaternions
from hrca.errors import InvalidInputError
from hrca.geometry import quat_angle, quat_normalize

#: Points each path is resampled to before aligning.
SAMPLES = 200
#: The weight of a rotation against a translation in the DTW distance [m/rad].
ANGLE_WEIGHT = 0.05


@dataclass(frozen=True)
class Path:
    """A tool path: times (N,) [s] from 0, positions (N, 3) [m], quaternions (N, 4) (w, x, y, z)."""

    times: NDArray
    positions: NDArray
    quaternions: NDArray


@dataclass(frozen=True)
class MeanPath:
    """The time-aligned mean of several paths and their spread about it.

    Parameters
    ----------
    path : Path
        The mean, `SAMPLES` points over the mean duration.
    spread_m : numpy.ndarray, (SAMPLES,)
        RMS distance of the aligned paths from the mean position at each point [m].
    spread_rad : numpy.ndarray, (SAMPLES,)
        RMS angle of the aligned orientations from the mean at each point [rad].
    end_spread_m : float
        RMS distance of the paths' last positions from the mean's [m].
    durations : numpy.ndarray, (K,)
        The paths' durations [s].
    """

    path: Path
    spread_m: NDArray
    spread_rad: NDArray
    end_spread_m: float
    durations: NDArray


def _resampled(path: Path) -> tuple[NDArray, NDArray]:
    at = np.linspace(path.times[0], path.times[-1], SAMPLES)
    return resample(path.times, path.positions, at), resample_quaternions(
        path.times, path.quaternions, at
    )


def _pose_distances(
    positions: NDArray, quaternions: NDArray, ref_positions: NDArray, ref_quaternions: NDArray
) -> NDArray:
    """Distances (M, M) between every pose of one path and every pose of the reference."""
    translation = np.linalg.norm(positions[:, None] - ref_positions[None], axis=2)
    dots = np.abs(quaternions @ ref_quaternions.T).clip(max=1.0)
    return translation + ANGLE_WEIGHT * 2.0 * np.arccos(dots)


def dtw_path(cost: NDArray) -> NDArray:
    """The monotonic alignment (L, 2) of minimal summed `cost` (M, R): index pairs (i, j) from
    (0, 0) to (M − 1, R − 1), each step advancing i, j or both."""
    m, r = cost.shape
    total = np.full((m + 1, r + 1), np.inf)
    total[0, 0] = 0.0
    for i in range(1, m + 1):
        row, above = total[i], total[i - 1]
        diagonal = np.minimum(above[:-1], above[1:])  # from (i-1, j-1) or (i-1, j)
        step = cost[i - 1] + diagonal
        for j in range(1, r + 1):  # from (i, j-1): a running minimum along the row
            row[j] = min(step[j - 1], row[j - 1] + cost[i - 1, j - 1])
    pairs = [(m - 1, r - 1)]
    i, j = m, r
    while (i, j) != (1, 1):
        options = ((total[i - 1, j - 1], i - 1, j - 1), (total[i - 1, j], i - 1, j))
        options += ((total[i, j - 1], i, j - 1),)
        _, i, j = min(options, key=lambda option: option[0])
        pairs.append((i - 1, j - 1))
    return np.array(pairs[::-1])


def mean_path(paths: Sequence[Path]) -> MeanPath:
    """The time-aligned mean of `paths` (≥ 2, in one frame) and their spread.

    Raises
    ------
    InvalidInputError
        With fewer than 2 paths, or a path of fewer than 3 samples.
    """
    if len(paths) < 2:
        raise InvalidInputError(f"averaging needs ≥ 2 demonstrations, got {len(paths)}")
    for k, path in enumerate(paths):
        if path.times.size < 3:
            raise InvalidInputError(f"demonstration {k} has only {path.times.size} samples")
    durations = np.array([p.times[-1] - p.times[0] for p in paths])
    reference = int(np.argsort(durations)[len(paths) // 2])
    resampled = [_resampled(p) for p in paths]
    ref_positions, ref_quaternions = resampled[reference]
    aligned_positions, aligned_quaternions = [], []
    for positions, quaternions in resampled:
        quaternions = (
            quaternions * np.where(quaternions @ ref_quaternions[0] < 0.0, -1.0, 1.0)[:, None]
        )
        pairs = dtw_path(_pose_distances(positions, quaternions, ref_positions, ref_quaternions))
        counts = np.bincount(pairs[:, 1], minlength=SAMPLES)[:, None]
        p = np.zeros((SAMPLES, 3))
        np.add.at(p, pairs[:, 1], positions[pairs[:, 0]])
        q = np.zeros((SAMPLES, 4))
        signs = np.where(
            np.sum(quaternions[pairs[:, 0]] * ref_quaternions[pairs[:, 1]], 1) < 0, -1, 1
        )
        np.add.at(q, pairs[:, 1], signs[:, None] * quaternions[pairs[:, 0]])
        aligned_positions.append(p / counts)
        aligned_quaternions.append(quat_normalize(q / counts))
    positions = np.stack(aligned_positions)  # (K, SAMPLES, 3)
    quaternions = np.stack(aligned_quaternions)
    mean_positions = positions.mean(axis=0)
    mean_quaternions = quat_normalize(quaternions.sum(axis=0))
    spread_m = np.sqrt(np.mean(np.sum((positions - mean_positions) ** 2, axis=2), axis=0))
    angles = quat_angle(quaternions, mean_quaternions[None])
    spread_rad = np.sqrt(np.mean(angles**2, axis=0))
    ends = np.array([p.positions[-1] for p in paths])
    end_spread = float(np.sqrt(np.mean(np.sum((ends - mean_positions[-1]) ** 2, axis=1))))
    times = np.linspace(0.0, float(durations.mean()), SAMPLES)
    return MeanPath(
        Path(times, mean_positions, mean_quaternions), spread_m, spread_rad, end_spread, durations
    )
