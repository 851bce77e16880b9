"""The force-guided search's pieces: the spiral and the settings."""

import numpy as np
import pytest

from hrca.assembly.search import SearchSettings, spiral_offset
from hrca.errors import InvalidInputError


def test_the_spiral_moves_out_one_pitch_per_turn_at_the_set_speed():
    pitch = 0.001
    s = np.linspace(0.0, 0.2, 20001)  # 20 cm of path
    points = np.array([spiral_offset(v, pitch) for v in s])
    radius = np.linalg.norm(points, axis=1)
    assert np.all(np.diff(radius) >= 0.0)  # never comes back in
    theta = np.unwrap(np.arctan2(points[:, 1], points[:, 0]))
    np.testing.assert_allclose(radius[1:], pitch * theta[1:] / (2 * np.pi), rtol=1e-9)
    # Past the first turn, the path length matches the arc length to a few per cent.
    path = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))))
    later = s > 0.02
    assert np.abs(path[later] / s[later] - 1.0).max() < 0.05
    # Neighbouring turns are a pitch apart: no gap wider than the opening catches.
    assert radius[-1] == pytest.approx(np.sqrt(pitch * 0.2 / np.pi), rel=1e-9)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"mode": "spiral"}, "search mode must be one of"),
        ({"pitch": 0.0}, "pitch must be a finite number > 0"),
        ({"max_radius": float("nan")}, "max_radius must be a finite number > 0"),
        ({"force": 40.0}, "the search force 40.0 N must be below its limit 30.0 N"),
    ],
)
def test_bad_settings_are_refused(changes, message):
    with pytest.raises(InvalidInputError, match=message):
        SearchSettings(**changes)
