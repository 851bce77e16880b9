"""Time alignment and the mean of several demonstrations."""

import numpy as np
import pytest

from hrca.assembly.alignment import SAMPLES, Path, dtw_path, mean_path
from hrca.errors import InvalidInputError
from hrca.geometry import quat_exp, quat_multiply


def _path(warp, duration, offset=(0.0, 0.0, 0.0)):
    """One geometric path (a quarter circle of 0.1 m while turning 0.5 rad about z)
    traversed with the time warp `warp` (phase → phase) in `duration` [s]."""
    times = np.linspace(0.0, duration, 600)
    s = warp(times / duration)
    positions = np.stack(
        (0.1 * np.cos(s * np.pi / 2), 0.1 * np.sin(s * np.pi / 2), 0.05 * s), axis=1
    ) + np.asarray(offset)
    quaternions = quat_multiply([1.0, 0.0, 0.0, 0.0], quat_exp(np.outer(0.25 * s, [0, 0, 1])))
    return Path(times, positions, quaternions)


def test_the_same_path_at_different_paces_averages_to_itself():
    paths = [
        _path(lambda u: u, 2.0),
        _path(lambda u: u**1.5, 2.6),
        _path(lambda u: np.sin(u * np.pi / 2), 1.8),
    ]
    mean = mean_path(paths)
    assert mean.path.times.shape == (SAMPLES,)
    assert mean.path.times[-1] == pytest.approx(np.mean([2.0, 2.6, 1.8]))
    # On the path: radius 0.1 m, height 0.05·s with s from the angle.
    p = mean.path.positions
    angle = np.arctan2(p[:, 1], p[:, 0])
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), 0.1, atol=2e-4)
    np.testing.assert_allclose(p[:, 2], 0.05 * angle / (np.pi / 2), atol=5e-4)
    np.testing.assert_allclose(p[[0, -1]], [[0.1, 0.0, 0.0], [0.0, 0.1, 0.05]], atol=1e-4)
    assert mean.spread_m.max() < 1e-3  # aligned, the paces do not count as spread
    assert mean.end_spread_m < 1e-4  # every path ends at the same point


def test_the_spread_is_the_distance_between_the_paths():
    paths = [_path(lambda u: u, 2.0, (0.0, 0.0, 0.002)), _path(lambda u: u, 2.0, (0, 0, -0.002))]
    mean = mean_path(paths)
    # (DTW may pair points a little along the path, where that brings them nearer: ≤ 5 %)
    np.testing.assert_allclose(mean.spread_m, 0.002, atol=1e-4)
    np.testing.assert_allclose(mean.spread_rad, 0.0, atol=2e-3)  # (the same pairing)
    assert mean.end_spread_m == pytest.approx(0.002, abs=1e-4)


def test_dtw_aligns_monotonically_from_end_to_end():
    cost = np.abs(np.subtract.outer(np.linspace(0, 1, 30) ** 2, np.linspace(0, 1, 20)))
    pairs = dtw_path(cost)
    assert (tuple(pairs[0]), tuple(pairs[-1])) == ((0, 0), (29, 19))
    steps = np.diff(pairs, axis=0)
    assert np.all((steps >= 0) & (steps <= 1))
    assert np.all(steps.sum(axis=1) >= 1)


def test_fewer_than_two_paths_are_refused():
    with pytest.raises(InvalidInputError, match="≥ 2"):
        mean_path([_path(lambda u: u, 1.0)])
