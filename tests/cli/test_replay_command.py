"""`hrca replay`: a short demonstration replayed in the twin, and what it refuses."""

import numpy as np
import pytest
from typer.testing import CliRunner

from hrca.cli import app
from hrca.geometry import Pose
from hrca.profiles import smoothstep
from hrca.recording import DemonstrationWriter

runner = CliRunner()

#: Where the twin's tool starts, pointing down (T_base_tool).
TWIN_HOME = Pose([0.45, 0.0, 0.3], [0.0, 1.0, 0.0, 0.0])


def write_descent(path, depth=0.05, duration=1.0, period=0.004, start=TWIN_HOME):
    """A demonstration file: the tool going `depth` [m] straight down from `start` in
    `duration` [s] (smoothstep), still for 0.2 s at both ends."""
    n = round(duration / period)
    s = np.concatenate((np.zeros(50), smoothstep(np.arange(n + 1) / n), np.ones(50)))
    writer = DemonstrationWriter(
        path,
        robot="test",
        controller="ktc",
        gains={"stiffness": np.full(6, 100.0)},
        T_tool_sensor=Pose(),
        sensor_frame="sensor",
        overwrite=True,
    )
    with writer:
        for i, fraction in enumerate(s):
            pose = Pose(start.position - [0.0, 0.0, depth * fraction], start.quaternion)
            writer.append(i * period, pose, np.zeros(6), np.zeros(6), np.zeros(6), pose)
    return path


def test_a_demonstration_replays_in_the_twin(tmp_path):
    demo = write_descent(tmp_path / "descent.h5")
    result = runner.invoke(app, ["replay", str(demo), "--speed", "0.5"])
    assert result.exit_code == 0, result.output
    assert "[replay]" in result.output
    assert "Replayed at speed fraction 0.5" in result.output
    assert "tracking error" in result.output
    assert "home within" in result.output


@pytest.mark.parametrize(
    ("depth", "start", "message"),
    [
        (0.35, TWIN_HOME, "leaves the workspace"),
        (0.05, Pose([0.45, 0.4, 0.3], [0.0, 1.0, 0.0, 0.0]), "from the start of"),
    ],
)
def test_a_replay_that_fails_a_check_is_refused(tmp_path, depth, start, message):
    demo = write_descent(tmp_path / "descent.h5", depth=depth, start=start)
    result = runner.invoke(app, ["replay", str(demo)])
    assert result.exit_code == 1
    assert "[refused]" in result.output
    assert message in result.output


def test_a_file_that_is_neither_is_an_error(tmp_path):
    other = tmp_path / "notes.txt"
    other.write_text("notes")
    result = runner.invoke(app, ["replay", str(other)])
    assert result.exit_code == 1
    assert "neither a demonstration (HDF5) nor a skill (JSON)" in result.output


def test_a_hole_for_a_demonstration_is_an_error(tmp_path):
    demo = write_descent(tmp_path / "descent.h5")
    result = runner.invoke(app, ["replay", str(demo), "--hole", "1"])
    assert result.exit_code == 1
    assert "a hole applies to a skill only" in result.output
