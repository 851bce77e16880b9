"""A bar carried while the robot approaches, in the twin: followed, the bolt ends in the true
hole; seen once, the task pushes it down where the bar no longer is (and cannot tell)."""

from hrca.experiments.moving_bar import FIRST_SEED, _trial
from hrca.vision.pipeline import ClassicalHoleDetector


def test_following_the_hole_inserts_into_the_carried_bar(skill):
    row = _trial(skill, ClassicalHoleDetector(), (FIRST_SEED, True))
    assert row["carried_mm"] > 20.0
    assert row["success"], row["message"]
    assert row["final_error_mm"] < 0.5
    assert row["peak_command_speed_mps"] < 0.25  # within the KTC's speed limit
    assert 0.0 < row["peak_bar_speed_mps"] < 0.2


def test_seen_once_the_bolt_misses_the_carried_bar(skill):
    row = _trial(skill, ClassicalHoleDetector(), (FIRST_SEED, False))
    assert not row["success"]
    assert row["reported_success"]  # the hazard the report names
