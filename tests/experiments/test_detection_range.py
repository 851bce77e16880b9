"""The detection-range experiment on two angles (the full sweep runs by hand)."""

import json

from hrca.experiments.detection_range import detection_range_experiment


def test_a_flat_bar_is_found_and_one_turned_far_away_is_not(tmp_path):
    results = detection_range_experiment(tmp_path, angles_deg=(0.0, 85.0), scenes=1)
    written = json.loads((tmp_path / "results.json").read_text())
    assert written["angles_deg"] == [0.0, 85.0]
    for kind in ("learned", "classical"):
        rates = results[kind]["detection_rate"]
        assert len(rates) == 3
        assert all(len(per_hole) == 2 for per_hole in rates)
        assert [per_hole[0] for per_hole in rates] == [1.0, 1.0, 1.0]
        assert sum(per_hole[1] for per_hole in rates) < 3.0  # nearly edge-on: not all found
        assert results[kind]["median_error_mm"][0] < 1.0
    assert (tmp_path / "detection_range.png").read_bytes()[:4] == b"\x89PNG"
    assert "| 0 |" in (tmp_path / "report.md").read_text()
