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


def test_jerk_of_a_cubic_is_its_third_derivative():
    times = np.linspace(0.0, 2.0, 401)
    positions = np.stack([0.5 * times**3, np.zeros_like(times), -(times**3) / 6], axis=1)
    j = jerk(times, positions)
    assert j[10:-10] == pytest.approx(np.tile([3.0, 0.0, -1.0], (381, 1)), abs=1e-6)
    run = DemonstrationRun("ktc", times, positions, np.ones((401, 3)), True, "NONE")
    figures = measures(run)
    assert figures["time_s"] == pytest.approx(2.0)
    assert figures["peak_force_n"] == pytest.approx(np.sqrt(3.0))
