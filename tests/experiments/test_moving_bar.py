"""The moving-bar experiment's files, on one seed (the 100 trials run by hand)."""

import json

from hrca.experiments.moving_bar import DISTANCE, TURN_DEG, moving_bar_experiment


def test_one_seed_is_run_followed_and_seen_once(skill, tmp_path):
    results = moving_bar_experiment(skill, 1, tmp_path)
    written = json.loads((tmp_path / "results.json").read_text())
    assert (written["format"], written["version"]) == ("hrca.experiment.moving_bar", 1)
    followed, once = results["per_trial"]
    assert (followed["tracking"], once["tracking"]) == (True, False)
    assert followed["carried_mm"] == once["carried_mm"]  # the same carry for both
    assert 1e3 * DISTANCE[0] - 1e-6 <= followed["carried_mm"] <= 1e3 * DISTANCE[1] + 1e-6
    assert followed["turned_deg"] <= TURN_DEG + 1e-6
    assert followed["success"], followed["message"]
    assert followed["peak_command_speed_mps"] < 0.25  # the KTC's speed limit
    assert once["peak_bar_speed_mps"] is None
    assert "| follows the hole | 1/1 |" in (tmp_path / "report.md").read_text()
