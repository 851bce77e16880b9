"""The generalisation experiment's files, on two trials (the full 20 and 500 run by hand)."""

import json

import pytest

from hrca.experiments.generalization import generalization_experiment


def test_two_trials_write_the_results(skill, tmp_path):
    results = generalization_experiment(skill, 2, tmp_path, detector="classical")
    assert results["trials"] == 2
    written = json.loads((tmp_path / "results.json").read_text())
    assert set(written) >= {"trials", "successes", "success_rate", "per_trial"}
    assert written["successes"] == 2
    assert written["joint_fit"] is True
    assert "the holes fitted jointly to the bar" in (tmp_path / "report.md").read_text()
    for row in written["per_trial"]:
        assert set(row) >= {
            "hole",
            "success",
            "localization_error_mm",
            "final_error_mm",
            "bar_yaw_deg",
        }
        assert row["localization_error_mm"] < 1.0
    assert "success: 2/2" in (tmp_path / "report.md").read_text()


def test_workers_give_the_same_results(skill, tmp_path):
    one = generalization_experiment(skill, 2, tmp_path / "one", detector="classical")
    two = generalization_experiment(skill, 2, tmp_path / "two", detector="classical", workers=2)
    # Outcomes, holes and messages are the same; the figures were computed in other
    # processes (another skill object, loaded from its dict): equal to a nanometre (1e-6 mm)
    # and a micro-degree.
    assert len(one["per_trial"]) == len(two["per_trial"])
    for a, b in zip(one["per_trial"], two["per_trial"], strict=True):
        assert a.keys() == b.keys()
        for key, value in a.items():
            if isinstance(value, float):
                assert b[key] == pytest.approx(value, rel=0, abs=1e-6), key
            else:
                assert b[key] == value, key
