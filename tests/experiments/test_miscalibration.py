"""The miscalibration experiment's files, on one seed (the sweep, the 200-trial figures and
the learning sequences run by hand: docs/assembly.md)."""

import json

import numpy as np
import pytest

from hrca.experiments.miscalibration import calibration_error, miscalibration_experiment


def test_the_calibration_error_has_the_stated_size_and_depends_on_the_seed_only():
    a, b = calibration_error(3000, 2.0, 0.5), calibration_error(3000, 2.0, 0.5)
    assert np.linalg.norm(a.position) == pytest.approx(0.002, rel=1e-12)
    assert np.degrees(a.distance(a.__class__())[1]) == pytest.approx(0.5, rel=1e-9)
    assert a.to_dict() == b.to_dict()  # same seed, same path: the same draws
    assert calibration_error(3001, 2.0, 0.5).to_dict() != a.to_dict()


def test_one_seed_writes_the_sweep_and_a_learning_sequence(skill, tmp_path):
    results = miscalibration_experiment(
        skill,
        1,
        tmp_path,
        errors=((1.0, 0.3),),
        clearances=(0.2,),
        treatments=("no search", "search, admittance"),
        learning_runs=2,
    )
    written = json.loads((tmp_path / "results.json").read_text())
    assert (written["format"], written["version"]) == ("hrca.experiment.miscalibration", 1)
    assert [(r["treatment"], r["trials"]) for r in written["summary"]] == [
        ("no search", 1),
        ("search, admittance", 1),
    ]
    none, searched = results["per_trial"]
    assert (none["seed"], searched["seed"]) == (3000, 3000)
    # The same scene and the same camera error for both: the same localisation.
    assert none["localization_error_mm"] == pytest.approx(searched["localization_error_mm"])
    assert not none["searched"]
    # One sequence without the learner and one with, two runs each.
    assert [(s["learner"], len(s["runs"])) for s in written["learning"]] == [(False, 2), (True, 2)]
    report = (tmp_path / "report.md").read_text()
    assert "| 1 mm, 0.3° | 0.2 mm |" in report
    assert "Learning over runs" in report
