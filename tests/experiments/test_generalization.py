"""The generalisation experiment's files, on two trials (the full 20 and 500 run by hand)."""

import json

from hrca.experiments.generalization import generalization_experiment


def test_two_trials_write_the_results(skill, tmp_path):
    results = generalization_experiment(skill, 2, tmp_path, detector="classical")
    assert results["trials"] == 2
    written = json.loads((tmp_path / "results.json").read_text())
    assert set(written) >= {"trials", "successes", "success_rate", "per_trial"}
    assert written["successes"] == 2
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
    assert one["per_trial"] == two["per_trial"]
