"""Teaching in the twin with the KTC, and the experiment's measures."""

import numpy as np
import pytest

from hrca.cell.twin.teaching import DemonstrationRun
from hrca.control.admittance import KTCGains
from hrca.experiments.ktc import (
    PERSON,
    ModelChoice,
    compare,
    demonstrate,
    jerk,
    measures,
    report,
)
from hrca.recording import read_demonstration
from hrca.sim.drive_train import DRIVE_TRAIN


@pytest.fixture(scope="module")
def ktc_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("ktc") / "demo.h5"
    return demonstrate("ktc", scene_seed=0, person_seed=1, out=path), path


def test_a_ktc_demonstration_ends_with_the_bolt_in_the_hole(ktc_run):
    run, _ = ktc_run
    assert run.inserted
    assert run.stop == "NONE"
    figures = measures(run)
    # The paper's KTC needed about 12 N; the native teach mode more than 50 N.
    assert figures["peak_force_n"] < 30.0
    assert 5.0 < figures["time_s"] < 40.0


def test_the_demonstration_file_holds_the_run(ktc_run):
    run, path = ktc_run
    demo = read_demonstration(path)
    assert demo.complete
    assert demo.metadata["controller"] == "ktc"
    # Described as every writer describes it: the KTC's own control frame (base by default).
    assert demo.metadata["control_frame"] == KTCGains().frame.name.lower() == "base"
    assert demo.metadata["sensor_frame"] == "sensor"
    np.testing.assert_array_equal(demo.gains["stiffness"], KTCGains().stiffness)  # stored
    assert len(demo) >= run.times.size
    assert demo.hole is not None
    assert np.all(np.diff(demo.times) > 0)
    assert np.allclose(np.linalg.norm(demo.quaternions, axis=1), 1.0)


def noisy_reach_run(noise: float = 1e-6) -> DemonstrationRun:
    """A 10 cm minimum-jerk reach in 3 s, sampled every 3.5 ms with `noise` [m] on it."""
    times = np.arange(0.0, 3.0, 0.0035)
    u = times / 3.0
    path = 0.1 * u**3 * (10 - 15 * u + 6 * u**2)
    positions = np.stack([path, 0 * path, -path], axis=1)
    positions += np.random.default_rng(0).normal(0.0, noise, positions.shape)
    return DemonstrationRun("ktc", times, positions, np.ones((times.size, 3)), True, "NONE")


def test_jerk_measures_of_a_noisy_minimum_jerk_reach():
    """Triple differences of raw 3.5 ms samples turn 1 µm of noise into tens of m/s³, a
    hundred times the motion's own jerk; with the low-pass, jerk norm and maximum jerk are
    those of the motion itself."""
    run = noisy_reach_run()
    times, positions = run.times, run.positions
    u = times / 3.0
    exact = np.sqrt(2.0) * np.abs(0.1 * (60 - 360 * u + 360 * u**2) / 27.0)  # |jerk| [m/s³]
    inner = slice(100, -100)
    j = np.linalg.norm(jerk(times, positions), axis=1)
    assert np.abs(j[inner] - exact[inner]).max() < 0.05 * exact.max()
    figures = measures(run)
    assert figures["jerk_norm"] == pytest.approx(np.sqrt(np.mean(exact**2)), rel=0.03)
    assert figures["max_jerk"] == pytest.approx(exact.max(), rel=0.03)
    assert figures["time_s"] == pytest.approx(times[-1])
    assert figures["peak_force_n"] == pytest.approx(np.sqrt(3.0))
    assert figures["jerk_norm_6hz"] == figures["jerk_norm"]  # the same path
    assert figures["jerk_norm_raw"] > 20 * exact.max()  # unfiltered: the noise
    assert figures["jerk_norm_3hz"] < figures["jerk_norm_12hz"] < figures["jerk_norm_raw"]


def test_both_arms_have_the_same_person_and_only_the_controller_differs():
    """The native arm's person is the KTC arm's: the same draws from the person's stream,
    although the KTC arm read the sensor for its tool calibration first."""
    ktc = demonstrate("ktc", scene_seed=0, person_seed=7, max_duration=0.5)
    native = demonstrate("native", scene_seed=0, person_seed=7, max_duration=0.5)
    other = demonstrate("ktc", scene_seed=0, person_seed=8, max_duration=0.5)
    assert ktc.person == native.person  # same draws, same path: exact
    assert other.person != ktc.person
    assert 0.10 <= ktc.person[0] <= 0.15
    assert 8.0 <= ktc.person[1] <= 12.0


def test_a_native_demonstration_file_names_its_drive_train(tmp_path):
    demonstrate("native", scene_seed=0, person_seed=3, out=tmp_path / "native.h5", max_duration=0.3)
    demo = read_demonstration(tmp_path / "native.h5")
    assert demo.metadata["controller"] == "native"
    assert demo.metadata["sensor_frame"] == "sensor"
    np.testing.assert_array_equal(demo.gains["coulomb"], DRIVE_TRAIN.coulomb)  # stored


def test_a_model_choice_sets_the_caps_and_the_friction():
    choice = ModelChoice(friction_scale=0.5, max_force=70.0, max_torque=8.0)
    assert choice.person().max_force == 70.0
    assert choice.person().max_torque == 8.0
    assert choice.person().stiffness == PERSON.stiffness  # nothing else of the person
    assert choice.drive_train().coulomb == pytest.approx(
        [0.5 * c for c in DRIVE_TRAIN.coulomb], rel=1e-12
    )
    assert choice.drive_train().armature == pytest.approx(DRIVE_TRAIN.armature, rel=1e-12)


def test_the_native_arm_pushes_up_to_the_chosen_cap_and_no_further():
    choice = ModelChoice(friction_scale=1.5, max_force=70.0)
    run = demonstrate("native", 0, 100, None, 3.0, choice.person(), choice.drive_train())
    peak = np.linalg.norm(run.hand_forces, axis=1).max()
    assert 60.0 < peak <= 70.0 + 1e-9  # the drive train needs more than 50 N


def test_the_comparison_reports_inserted_demonstrations_only():
    """15 s per demonstration: the KTC arm inserts, the native arm does not get that far, and
    its measures are left empty rather than averaged over runs cut short."""
    results = compare(1, max_duration=15.0)
    assert results["ktc"]["inserted"] == [True]
    assert results["native"]["inserted"] == [False]
    assert results["native"]["time_s"] is None
    assert len(results["ktc"]["time_s"]["values"]) == 1
    assert {"jerk_norm_raw", "jerk_norm_3hz", "jerk_norm_6hz", "jerk_norm_12hz"} <= set(
        results["ktc"]
    )


def test_the_report_shows_every_cut_off_and_the_sensitivity_rows():
    statistic = {"mean": 1.0, "std": 0.1, "values": [1.0]}
    arm = {key: statistic for key in measures(noisy_reach_run())} | {"success": 1}
    none_inserted = dict.fromkeys(arm, None) | {"success": 0}
    row = {"friction_scale": 0.5, "max_force": 70.0, "max_torque": 15.0}
    row |= {"ktc": arm, "native": none_inserted}
    text = report({"demos": 1, "ktc": arm, "native": arm, "sensitivity": [row]})
    for cut_off in ("| none |", "| 3 Hz |", "| 6 Hz |", "| 12 Hz |"):
        assert cut_off in text
    assert "| 0.5 | 70 | 15 | ktc | 1.0 ± 0.1 |" in text
    assert "| 0.5 | 70 | 15 | native | — | — | — | — | 0/1 |" in text


def test_an_interrupted_demonstration_leaves_the_old_file_as_it_was(ktc_run, tmp_path, monkeypatch):
    """Ctrl-C half way through `hrca teach --out good.h5`: good.h5 is the old demonstration,
    what was recorded is beside it, unfinished."""
    import shutil

    from hrca.sim.teacher import SimulatedTeacher

    _, good = ktc_run
    path = tmp_path / "good.h5"
    shutil.copy(good, path)
    before = path.read_bytes()
    update, calls = SimulatedTeacher.update, []

    def interrupted(self):
        calls.append(1)
        if len(calls) > 200:
            raise KeyboardInterrupt
        update(self)

    monkeypatch.setattr(SimulatedTeacher, "update", interrupted)
    with pytest.raises(KeyboardInterrupt):
        demonstrate("ktc", scene_seed=0, person_seed=2, out=path)
    assert path.read_bytes() == before
    partial = read_demonstration(path.with_name("good.h5.partial"))
    assert not partial.complete
    assert len(partial) > 0
