"""The steps experiment: how an inferred boundary is scored, and its files in test mode (a few
whole assemblies in the twin without a pedal; the 200 run by hand)."""

import json

import pytest
from typer.testing import CliRunner

from hrca.cli import app
from hrca.experiments.steps import WINDOW, _score, summarize


@pytest.mark.parametrize(
    ("truth", "left", "outcome"),
    [
        (10.0, (10.6, 0.2), "hit"),
        (10.0, (10.0, 0.2), "hit"),  # at the true moment: not before it
        (10.0, (10.0 + WINDOW, 0.2), "hit"),
        (10.0, (9.9, -0.01), "early"),  # before the worker was out: a false trigger
        (10.0, (10.0 + WINDOW + 0.01, 0.2), "late"),
        (10.0, None, "missed"),
        (None, (5.0, 0.0), "early"),  # the worker never got out: any step is too early
    ],
)
def test_a_boundary_is_a_hit_only_within_the_window_after_the_true_moment(truth, left, outcome):
    mark = _score(truth, left, [])
    assert mark["outcome"] == outcome
    assert mark["hand_in_zone"] is (None if left is None else left[1] <= 0.0)


def test_the_summary_counts_precision_recall_and_starts_with_the_hand_in():
    marks = [
        _score(10.0, (10.5, 0.2), []),
        _score(10.0, (10.7, 0.1), ["lingered"]),
        _score(10.0, (9.0, -0.02), ["second look"]),
        _score(10.0, None, []),
    ]
    rows = [{"boundaries": {"bar_placed": m}} for m in marks]
    s = summarize(rows)["bar_placed"]
    assert (s["true"], s["detected"], s["hits"], s["early"], s["missed"]) == (4, 3, 2, 1, 1)
    assert s["precision"] == pytest.approx(2 / 3)
    assert s["recall"] == pytest.approx(2 / 4)
    assert s["delay_s"]["median"] == pytest.approx(0.6)
    assert s["delay_s"]["max"] == pytest.approx(0.7)
    assert s["started_with_hand_in_zone"] == 1
    assert s["min_hand_clearance_mm"] == pytest.approx(-20.0)
    assert s["by_behaviour"]["straight out"] == {"runs": 2, "hits": 1}
    assert summarize(rows)["parts_added"]["precision"] is None  # none reached HOLD


def test_test_mode_assembles_with_the_steps_seen_and_writes_the_files(skill, tmp_path):
    skill.save(tmp_path / "skill.json")
    out = tmp_path / "steps"
    command = ["experiment", "steps", "--test", "--skill", str(tmp_path / "skill.json")]
    result = CliRunner().invoke(app, [*command, "--out", str(out)])
    assert result.exit_code == 0, result.output
    results = json.loads((out / "results.json").read_text())
    assert (results["format"], results["version"]) == ("hrca.experiment.steps", 1)
    assert results["runs"] == 3
    assert results["successes"] == 3
    assert results["stopped_for_hand"] == 0  # the guard never took the tool for a hand
    for name in ("bar_placed", "parts_added"):
        s = results["boundaries"][name]
        assert (s["true"], s["hits"], s["precision"], s["recall"]) == (3, 3, 1.0, 1.0)
        assert s["started_with_hand_in_zone"] == 0
        assert s["min_hand_clearance_mm"] > 0.0
        assert 0.5 <= s["delay_s"]["median"] <= WINDOW  # at least the clear time
    for row in results["per_run"]:
        assert row["frames"] > 50
        for mark in row["boundaries"].values():
            assert mark["truth_s"] <= mark["detected_s"] <= mark["truth_s"] + WINDOW
    report = (out / "report.md").read_text()
    assert "| bar_placed | 3 | 3 | 3 | 0 | 0 | 0 | 100.0 % | 100.0 % |" in report
    assert "parts_added" in result.output
