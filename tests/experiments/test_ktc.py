"""Teaching in the twin with the KTC, and the experiment's measures."""

import numpy as np
import pytest

from hrca.experiments.ktc import DemonstrationRun, jerk, measures, teach
from hrca.recording import read_demonstration


@pytest.fixture(scope="module")
def ktc_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("ktc") / "demo.h5"
    return teach("ktc", scene_seed=0, person_seed=1, out=path), path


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
    assert len(demo) >= run.times.size
    assert demo.hole is not None
    assert np.all(np.diff(demo.times) > 0)
    assert np.allclose(np.linalg.norm(demo.quaternions, axis=1), 1.0)


def test_jerk_measures_of_a_noisy_minimum_jerk_reach():
    """Triple differences of raw 3.5 ms samples would turn 1 µm of noise into ~10⁴ m/s³; with
    the low-pass, jerk norm and maximum jerk are those of the motion itself."""
    times = np.arange(0.0, 3.0, 0.0035)
    u = times / 3.0
    path = 0.1 * u**3 * (10 - 15 * u + 6 * u**2)  # 10 cm minimum-jerk reach in 3 s
    positions = np.stack([path, 0 * path, -path], axis=1)
    positions += np.random.default_rng(0).normal(0.0, 1e-6, positions.shape)
    exact = np.sqrt(2.0) * np.abs(0.1 * (60 - 360 * u + 360 * u**2) / 27.0)  # |jerk| [m/s³]
    inner = slice(100, -100)
    j = np.linalg.norm(jerk(times, positions), axis=1)
    assert np.abs(j[inner] - exact[inner]).max() < 0.05 * exact.max()
    run = DemonstrationRun("ktc", times, positions, np.ones((times.size, 3)), True, "NONE")
    figures = measures(run)
    assert figures["jerk_norm"] == pytest.approx(np.sqrt(np.mean(exact**2)), rel=0.03)
    assert figures["max_jerk"] == pytest.approx(exact.max(), rel=0.03)
    assert figures["time_s"] == pytest.approx(times[-1])
    assert figures["peak_force_n"] == pytest.approx(np.sqrt(3.0))
