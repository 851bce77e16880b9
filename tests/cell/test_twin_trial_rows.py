"""Generalisation trials in the twin give the rows they gave before the twin was made
cheaper (benchmarks/trial_speed.py, docs/speed.md): two seeds with the classical detector
against values stored from the code before (commit 5646091, AMD EPYC, mujoco 4.0.1), where
the same machine gives them bit for bit."""

import pytest

from hrca.cell.twin.assembly import assemble_in_twin
from hrca.experiments.generalization import trial_record
from hrca.vision.pipeline import make_detector

#: The rows of seeds 1000 and 1001 (classical detector, the holes fitted jointly).
STORED = [
    {
        "seed": 1000,
        "hole": 2,
        "success": True,
        "message": "hole 2: inserted, held and released",
        "localization_error_mm": 0.06093246573413271,
        "final_error_mm": 0.050162197892352094,
        "approach_angle_deg": 0.7006372634499777,
        "hold_displacement_mm": 0.613252480519374,
        "bar_yaw_deg": 1.6607637531806603,
    },
    {
        "seed": 1001,
        "hole": 0,
        "success": True,
        "message": "hole 0: inserted, held and released",
        "localization_error_mm": 0.07147526399630592,
        "final_error_mm": 0.08776940498716133,
        "approach_angle_deg": 0.29960432620490296,
        "hold_displacement_mm": 0.34208068548810044,
        "bar_yaw_deg": -19.753051970385062,
    },
]
#: How far another CPU's floating point may take a figure (its contact physics and
#: rendering; the skill is taught anew there too): a hundredth of the figures' size, and
#: the bar's yaw, pure arithmetic on the seed, to 1e-9°.
TOLERANCE = {
    "localization_error_mm": 0.005,
    "final_error_mm": 0.005,
    "approach_angle_deg": 0.05,
    "hold_displacement_mm": 0.02,
    "bar_yaw_deg": 1e-9,
}


@pytest.mark.parametrize("stored", STORED, ids=lambda row: f"seed {row['seed']}")
def test_a_trial_gives_the_stored_row(skill, stored):
    row = trial_record(assemble_in_twin(skill, stored["seed"], make_detector("classical")))
    assert row.keys() == stored.keys()
    for key, value in stored.items():
        if key in TOLERANCE:
            assert row[key] == pytest.approx(value, rel=0, abs=TOLERANCE[key]), key
        else:
            assert row[key] == value, key
