"""The force-guided search: the spiral, the settings, and the search itself on a surface with
one opening (a stiff robot in position mode, the admittance on the sensor's push)."""

import numpy as np
import pytest

from hrca.assembly.search import BROKEN, HoleSearch, SearchSettings, spiral_offset
from hrca.devices import RobotMode, RobotState, Wrench
from hrca.errors import InvalidInputError
from hrca.geometry import Pose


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


class Surface:
    """A stiff robot pressing a point tip on a flat surface (z = 0, base frame) with one
    round opening: the tip goes where commanded, except that the surface stops it and pushes
    back with `stiffness` × the commanded penetration (the sensor reads it: tool, sensor and
    base axes alike)."""

    period = 0.0035

    def __init__(self, opening, radius=0.0006, stiffness=20000.0, nan_after=None):
        self.opening, self.radius, self.stiffness = np.asarray(opening), radius, stiffness
        self.command_pose = Pose([0.0, 0.0, 0.0])
        self.time, self.nan_after = 0.0, nan_after
        self.T_tool_sensor = Pose()
        self.modes = []

    def in_opening(self, position):
        return np.linalg.norm(position[:2] - self.opening) < self.radius

    def tip(self):
        p = self.command_pose.position.copy()
        if not self.in_opening(p):
            p[2] = max(p[2], 0.0)
        return p

    def state(self):
        return RobotState(self.time, Pose(self.tip()), np.zeros(6), np.zeros(6))

    def set_mode(self, mode, stiffness=None):
        self.modes.append(mode)

    def hold(self):
        return self.state()

    def command(self, pose):
        self.command_pose, self.time = pose, self.time + self.period
        return self.state()

    def read(self):
        p = self.command_pose.position
        push = 0.0 if self.in_opening(p) else self.stiffness * max(-p[2], 0.0)
        force = np.array([0.0, 0.0, push])
        if self.nan_after is not None and self.time > self.nan_after:
            force[0] = np.nan
        return Wrench(self.time, force, np.zeros(3))


@pytest.mark.parametrize("offset", [(0.002, 0.0), (-0.0015, 0.003)])
def test_in_position_mode_the_spiral_finds_an_opening_off_the_estimate(offset):
    world = Surface(offset)
    search = HoleSearch(world, world, Pose(), SearchSettings(mode="admittance"))
    result = search.run(depth=0.01)
    assert result.found, result.reason
    assert world.modes == [RobotMode.POSITION]
    # Found within the opening's radius of where it is, at the surface's height.
    np.testing.assert_allclose(result.T_base_hole.position[:2], offset, atol=0.0006)
    assert abs(result.T_base_hole.position[2]) < 0.0005
    np.testing.assert_allclose(result.distance, np.hypot(*offset), atol=0.0006)
    assert world.tip()[2] <= result.T_base_hole.position[2] - 0.01  # pushed to the depth
    # Found at the spiral's speed: about the path to its radius, π r² / pitch, at 8 mm/s.
    assert result.duration < 2 * np.pi * np.hypot(*offset) ** 2 / 0.001 / 0.008 + 1.0


def test_no_opening_within_the_radius_ends_the_search():
    world = Surface((0.010, 0.0))  # beyond the 7 mm of the spiral
    result = HoleSearch(world, world, Pose(), SearchSettings()).run(depth=0.01)
    assert not result.found
    assert result.reason == "no opening within 7 mm of the estimate"
    assert np.linalg.norm(world.tip()[:2]) <= 0.0071


def test_a_broken_reading_ends_the_search_at_once():
    world = Surface((0.005, 0.0), nan_after=0.5)
    result = HoleSearch(world, world, Pose(), SearchSettings()).run(depth=0.01)
    assert (result.found, result.reason) == (False, BROKEN)
    assert 0.5 <= result.duration < 0.51
    assert np.isfinite(world.command_pose.position).all()  # nothing NaN commanded
