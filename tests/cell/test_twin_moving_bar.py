"""A bar carried while the robot approaches, in the twin: followed, the bolt ends in the true
hole; seen once, the bolt goes down where the bar no longer is, and the look after the
insertion sees it: the task fails, backs off and holds instead of letting go."""

from hrca.experiments.moving_bar import FIRST_SEED, _trial
from hrca.vision.pipeline import ClassicalHoleDetector


def test_following_the_hole_inserts_into_the_carried_bar(skill):
    row = _trial(skill, ClassicalHoleDetector(), (FIRST_SEED, True))
    assert row["carried_mm"] > 20.0
    assert row["success"], row["message"]
    assert row["final_error_mm"] < 0.5
    assert row["peak_command_speed_mps"] < 0.25  # within the KTC's speed limit
    assert row["peak_command_acceleration_mps2"] < 2.0  # and its acceleration limit
    assert row["peak_tool_speed_mps"] < 0.25
    assert 0.0 < row["peak_bar_speed_mps"] < 0.2


def test_seen_once_the_bolt_misses_the_carried_bar_and_the_task_says_so(skill):
    row = _trial(skill, ClassicalHoleDetector(), (FIRST_SEED, False))
    assert not row["success"]
    assert not row["reported_success"]
    assert "insert: the bar moved: the target hole is now" in row["message"]
