"""The goal that follows a moving bar: smooth, rate-limited, frozen near the opening, and a
bar lost or too fast stops it."""

import itertools

import numpy as np
import pytest

from hrca.assembly.goal_tracking import BarLostError, GoalTracker, TrackingSettings
from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_exp, quat_log, quat_multiply

SETTINGS = TrackingSettings()
HOLE = Pose([0.5, 0.0, 0.12], [0.0, 1.0, 0.0, 0.0])
FAR = Pose([0.5, 0.0, 0.4])  # the tool, far above


def moved(pose, dx, turn=0.0):
    return Pose(
        pose.position + np.array([dx, 0.0, 0.0]),
        (Pose(np.zeros(3), quat_exp([0, 0, 0.5 * turn])) @ pose).quaternion,
    )


def test_the_goal_follows_the_bar_within_its_rate_limits():
    tracker = GoalTracker(HOLE, 0.0, SETTINGS)
    dt, goals = 0.0035, [tracker.goal]
    for k in range(1, 5):  # carried 4 cm and turned 10° over 0.4 s, seen every 0.1 s
        tracker.see(moved(HOLE, 0.01 * k, np.radians(2.5 * k)), 0.1 * k)
        goals += [tracker.step(dt, FAR) for _ in range(29)]
    target = moved(HOLE, 0.04, np.radians(10.0))
    goals += [tracker.step(dt, FAR) for _ in range(1000)]
    steps = [a.distance(b) for a, b in itertools.pairwise(goals)]
    assert max(d for d, _ in steps) <= SETTINGS.max_goal_speed * dt * (1 + 1e-9)
    assert max(a for _, a in steps) <= SETTINGS.max_goal_turn * dt * (1 + 1e-9)
    # Its velocity changes smoothly too, every cycle, when a new look comes in.
    velocities = np.diff([g.position for g in goals], axis=0) / dt
    changes = np.linalg.norm(np.diff(velocities, axis=0), axis=1)
    assert changes.max() <= SETTINGS.max_goal_acceleration * dt * (1 + 1e-6)
    turns = [
        2.0 * quat_log(quat_multiply(b.quaternion, a.inverse().quaternion)) / dt
        for a, b in itertools.pairwise(goals)
    ]
    turn_changes = np.linalg.norm(np.diff(turns, axis=0), axis=1)
    assert turn_changes.max() <= SETTINGS.max_goal_angular_acceleration * dt * (1 + 1e-6)
    assert goals[-1].distance(target)[0] < 1e-6  # arrived (3.5 s later)
    assert goals[-1].distance(target)[1] < 1e-6


def test_near_the_opening_the_approach_waits_for_the_bar_to_rest_then_the_goal_freezes():
    tool = Pose(HOLE.position + np.array([0.0, 0.0, 0.02]))  # 2 cm above the opening
    still = GoalTracker(HOLE, 0.0, SETTINGS)
    for k in range(1, 4):  # seen still for 0.3 s: frozen at once
        still.see(moved(HOLE, 1e-4 * (-1) ** k), 0.1 * k)  # ± 0.1 mm of detector noise
    assert still.step(0.0035, tool).distance(HOLE) == (0.0, 0.0)
    assert (still.frozen, still.hovering) == (True, False)
    tracker = GoalTracker(HOLE, 0.0, SETTINGS)
    tracker.see(moved(HOLE, 0.01), 0.2)  # moving at 5 cm/s
    goal = tracker.step(0.0035, tool)
    assert (tracker.frozen, tracker.hovering) == (False, True)
    assert goal.position[0] > HOLE.position[0]  # still following while it waits
    for k in range(3, 11):  # then at rest where it went
        tracker.see(moved(HOLE, 0.01), 0.1 * k)
        for _ in range(29):
            tracker.step(0.0035, tool)
    assert tracker.frozen
    assert tracker.goal.distance(moved(HOLE, 0.01))[0] < SETTINGS.settled_distance


def test_a_bar_that_never_comes_to_rest_stops_the_approach():
    tracker = GoalTracker(HOLE, 0.0, SETTINGS)
    tool = Pose(HOLE.position + np.array([0.0, 0.0, 0.02]))

    def nudged(first, last):  # 2 mm every 0.1 s, back and forth; 0.1 s of cycles each
        for k in range(first, last):
            tracker.see(moved(HOLE, 0.002 * (k % 2)), 0.1 * k)
            for _ in range(29):
                tracker.step(0.0035, tool)

    nudged(1, 99)  # 9.9 s of waiting
    with pytest.raises(BarLostError, match=r"has not come to rest within 10 s"):
        nudged(99, 110)


def test_a_bar_too_fast_or_out_of_view_stops_the_approach():
    tracker = GoalTracker(HOLE, 0.0, SETTINGS)
    with pytest.raises(BarLostError, match=r"faster than the 0\.2 m/s"):
        tracker.see(moved(HOLE, 0.025), 0.1)  # 25 mm in 0.1 s: 0.25 m/s
    tracker = GoalTracker(HOLE, 0.0, SETTINGS)
    tracker.see(None, 0.3)  # a frame without it: tolerated for a while
    with pytest.raises(BarLostError, match=r"has not been seen for 0\.70 s"):
        tracker.see(None, 0.7)
    tracker = GoalTracker(HOLE, 0.0, SETTINGS)
    tracker.see(moved(HOLE, 0.1), 0.1)  # 10 cm away: another hole, not a move


def test_bad_settings_are_refused():
    with pytest.raises(InvalidInputError, match="interval"):
        TrackingSettings(interval=0.0)
