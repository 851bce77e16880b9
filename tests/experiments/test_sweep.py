"""Sweeps: specs parsed and checked, a tiny sweep of twin trials writing its table, and an
interrupted sweep resumed without redoing what it did, to the same table."""

import json

import pytest

from hrca.errors import InvalidInputError
from hrca.experiments.sweep import (
    FIRST_SEED,
    PARAMETERS,
    Range,
    SweepSpec,
    load_spec,
    parse_param,
    run_sweep,
    sweep_trial,
    wilson_interval,
)

calls: list[tuple] = []


def _counted(skill, detector, item):
    calls.append(item[::2])  # (point, seed)
    return sweep_trial(skill, detector, item)


def _interrupted(skill, detector, item):
    if len(calls) == 2:  # after the first point's two trials
        raise KeyboardInterrupt
    return _counted(skill, detector, item)


def _cheap(skill, detector, item):
    """A stand-in trial (no twin) for what does not need one."""
    index, _, seed = item
    calls.append((index, seed))
    return {
        "point": index,
        "seed": seed,
        "success": seed % 2 == 0,
        "message": "done" if seed % 2 == 0 else "not inserted",
        "localization_error_mm": 0.1 * index + 0.01 * (seed - FIRST_SEED),
        "final_error_mm": None,
    }


def test_a_grid_crosses_the_values_in_order():
    spec = SweepSpec(
        dict([parse_param("calibration_error_mm=0,1.5"), parse_param("clearance_mm=0.1, 0.3,0.5")]),
        trials=3,
    )
    points = spec.points()
    assert len(points) == 6
    assert points[0] == {"calibration_error_mm": 0.0, "clearance_mm": 0.1}
    assert points[1] == {"calibration_error_mm": 0.0, "clearance_mm": 0.3}
    assert points[-1] == {"calibration_error_mm": 1.5, "clearance_mm": 0.5}
    assert spec.seeds() == [FIRST_SEED, FIRST_SEED + 1, FIRST_SEED + 2]


def test_a_random_search_draws_within_its_ranges_reproducibly(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text(
        'random = 5\nseed = 3\ntrials = 2\n[parameters]\ndetector = ["learned", "classical"]\n'
        "placement_yaw_deg = { low = 5.0, high = 30.0 }\n",
        encoding="utf-8",
    )
    spec = load_spec(path)
    assert spec.parameters["placement_yaw_deg"] == Range(5.0, 30.0)
    points = spec.points()
    assert len(points) == 5
    assert points == spec.points()  # the same draws every time
    assert all(5.0 <= p["placement_yaw_deg"] <= 30.0 for p in points)
    assert {p["detector"] for p in points} <= {"learned", "classical"}
    assert SweepSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert SweepSpec(spec.parameters, 2, 5, seed=4).points() != points


def test_bad_specs_are_refused():
    with pytest.raises(InvalidInputError, match="the parameters are calibration_error_mm"):
        parse_param("stiffness=1,2")
    with pytest.raises(InvalidInputError, match="no sweep parameter 'nope'"):
        SweepSpec({"nope": (1.0,)}, trials=1)
    with pytest.raises(InvalidInputError, match="is for a random search"):
        SweepSpec(dict([parse_param("clearance_mm=0.1:0.5")]), trials=1)
    with pytest.raises(InvalidInputError, match=r"clearance_mm must be in \(0"):
        SweepSpec({"clearance_mm": (0.0,)}, trials=1)
    with pytest.raises(InvalidInputError, match="detector must be one of"):
        SweepSpec({"detector": ("magic",)}, trials=1)
    with pytest.raises(InvalidInputError, match="NAME=V1"):
        parse_param("clearance_mm")


def test_wilson_interval():
    # Reference values of the Wilson score interval at 95 % (z = 1.96).
    assert wilson_interval(0, 10) == pytest.approx([0.0, 0.2775], abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx([0.7225, 1.0], abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx([0.2366, 0.7634], abs=1e-4)


def test_a_tiny_sweep_writes_its_table_and_resumes_to_the_same(skill, tmp_path):
    spec = SweepSpec({"clearance_mm": (0.2, 0.5)}, trials=2)
    calls.clear()
    whole = run_sweep(skill, spec, tmp_path / "whole", trial=_counted)
    assert len(calls) == 4
    for name in ("results.json", "report.md", "trials.jsonl", "spec.json"):
        assert (tmp_path / "whole" / name).is_file(), name
    assert (tmp_path / "whole" / "sweep_clearance_mm.png").read_bytes()[:4] == b"\x89PNG"
    written = json.loads((tmp_path / "whole" / "results.json").read_text())
    assert written == whole
    assert written["format"] == "hrca.sweep"
    assert [p["values"] for p in written["points"]] == [
        {"clearance_mm": 0.2},
        {"clearance_mm": 0.5},
    ]
    for point in written["points"]:
        assert point["trials"] == 2
        low, high = point["success_ci95"]
        assert low <= point["success_rate"] <= high
        assert point["localization_error_mm"]["n"] >= 1
    # The same scenes at both points: the same holes.
    rows = written["per_trial"]
    assert [r["hole"] for r in rows[:2]] == [r["hole"] for r in rows[2:]]
    assert "| 0.2 | " in (tmp_path / "whole" / "report.md").read_text()

    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        run_sweep(skill, spec, tmp_path / "stopped", trial=_interrupted)
    assert len((tmp_path / "stopped" / "trials.jsonl").read_text().splitlines()) == 2
    assert not (tmp_path / "stopped" / "results.json").exists()
    calls.clear()
    seen = []
    resumed = run_sweep(skill, spec, tmp_path / "stopped", trial=_counted, progress=seen.append)
    assert calls == [(1, FIRST_SEED), (1, FIRST_SEED + 1)]  # only the second point's trials
    assert seen[0].resumed == 2
    assert seen[0].points_done == 1
    assert seen[-1].trials_done == seen[-1].trials_total == 4
    # The same trials in one process: the same table, value for value.
    assert resumed == whole


def test_a_changed_spec_in_the_same_folder_is_refused(skill, tmp_path):
    calls.clear()
    run_sweep(skill, SweepSpec({"clearance_mm": (0.2,)}, trials=2), tmp_path, trial=_cheap)
    run_sweep(skill, SweepSpec({"clearance_mm": (0.2,)}, trials=2), tmp_path, trial=_cheap)
    assert len(calls) == 2  # the second run found everything done
    with pytest.raises(InvalidInputError, match="holds a sweep with another spec"):
        run_sweep(skill, SweepSpec({"clearance_mm": (0.3,)}, trials=2), tmp_path, trial=_cheap)


def test_a_line_cut_short_is_run_again(skill, tmp_path):
    spec = SweepSpec({"search": ("off", "stiffness")}, trials=2)
    calls.clear()
    run_sweep(skill, spec, tmp_path, trial=_cheap)
    log = tmp_path / "trials.jsonl"
    lines = log.read_text().splitlines()
    log.write_text("\n".join(lines[:3]) + "\n" + lines[3][:10], encoding="utf-8")  # a crash
    calls.clear()
    results = run_sweep(skill, spec, tmp_path, trial=_cheap)
    assert calls == [(1, FIRST_SEED + 1)]
    assert [p["successes"] for p in results["points"]] == [1, 1]
    assert results["points"][1]["failures"] == {"not inserted": 1}
    assert "search = " not in (tmp_path / "report.md").read_text()  # varied, not fixed
    assert set(results["fixed"]) == set(PARAMETERS) - {"search"}


def test_the_command_lists_and_refuses_parameters(tmp_path):
    from typer.testing import CliRunner

    from hrca.cli import app

    runner = CliRunner()
    listed = runner.invoke(app, ["sweep", "--list"])
    assert listed.exit_code == 0
    assert all(name in listed.output for name in PARAMETERS)
    refused = runner.invoke(app, ["sweep", "--param", "nope=1", "--out", str(tmp_path)])
    assert refused.exit_code == 1
    assert "no sweep parameter 'nope'" in refused.output
    engine = runner.invoke(
        app, ["sweep", "--param", "clearance_mm=0.2", "--engine", "spark", "--out", str(tmp_path)]
    )
    assert engine.exit_code == 1
    assert "engine must be one of" in engine.output
    assert not (tmp_path / "spec.json").exists()  # refused before anything ran


def test_a_point_of_ktc_gains_teaches_its_own_demonstration(skill, tmp_path):
    spec = SweepSpec({"ktc_stiffness": (1500.0,)}, trials=1)
    results = run_sweep(skill, spec, tmp_path)
    (row,) = results["per_trial"]
    assert row["teaching_time_s"] > 5.0  # the demonstration, taught with Ks = 1500 N/m
    assert row["success"]
    assert results["fixed"]["ktc_accommodation"] == 0.012
