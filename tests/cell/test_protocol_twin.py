"""The whole story on the protocol-level twin: `ProtocolTwin` serves Mxt, RDT, a RealSense
recording and the pedal's input events from the MuJoCo twin on loopback, its scripted person
teaching and assembling; the real drivers (`hrca.cell.real`, as ``--backend melfa``) teach,
the skill is learned from the recorded demonstration, and the assembly puts the bolt into the
true hole of the twin."""

import logging
import os
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hrca.assembly.skill import Skill
from hrca.cell.config import load_cell_config
from hrca.cell.events import EventBus, Message, StepChanged
from hrca.cell.real import assemble_on_cell, teach_on_cell
from hrca.cell.twin.protocol_cell_file import protocol_cell_file
from hrca.cell.twin.protocol_server import ProtocolTwin
from hrca.cell.twin.scripted_person import Mode
from hrca.errors import DeviceError, FileFormatError
from hrca.recording import read_demonstration
from hrca.sim.carry import hole_poses_now
from hrca.vision.pipeline import make_detector

pytest.importorskip("pyrealsense2")
pytest.importorskip("evdev")

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "configs" / "twin-cell.toml"
TEACH_SCENE, ASSEMBLY_SCENE = 0, 1003


def twin_cell_file(tmp_path: Path, **replace: str) -> Path:
    """configs/twin-cell.toml with free ports and the recording in `tmp_path`, with each
    `replace` (old text → new) made."""
    path = protocol_cell_file(SHIPPED, tmp_path)
    text = path.read_text()
    for old, new in replace.items():
        text = text.replace(old, new)
    path.write_text(text)
    return path


def steps_of(events: EventBus) -> list[str]:
    """The steps published on `events` (messages logged, to tell why a session failed)."""
    steps: list[str] = []

    def listen(event) -> None:
        if isinstance(event, StepChanged):
            steps.append(event.step)
        elif isinstance(event, Message):
            logging.getLogger(__name__).info("%s: %s", event.level, event.text)

    events.subscribe(listen)
    return steps


@pytest.fixture(scope="module")
def taught(tmp_path_factory):
    """One demonstration through the real drivers on the twin of TEACH_SCENE: the cell file,
    the steps seen, the outcome, the person's actions, the recorded file and the true hole."""
    folder = tmp_path_factory.mktemp("protocol-twin")
    config = load_cell_config(twin_cell_file(folder))
    events = EventBus()
    steps = steps_of(events)
    with ProtocolTwin(config, TEACH_SCENE, Mode.TEACH) as twin:
        detector = make_detector("classical")
        outcome = teach_on_cell(config, folder / "demo.h5", detector, events=events)
        hole = twin.cell.scene.hole_poses()[twin.cell.scene.target_hole]
        person = [what for _, what in twin.person.actions]
    return config, steps, outcome, person, folder / "demo.h5", hole


def test_a_demonstration_through_the_real_drivers_reaches_the_hole(taught):
    _, steps, outcome, person, path, taught_hole = taught
    assert outcome.stop.name == "NONE", outcome
    assert steps == ["wait_for_start", "teaching", "done"]
    assert person == ["presses to start, hands off", "has the bolt in, presses to end"]
    demo = read_demonstration(path)
    assert demo.complete
    assert [name for _, name in demo.events] == ["pedal", "pedal"]
    # The demonstration reached the twin's target hole: the tip 10 mm or more down its axis.
    end = taught_hole.inverse().transform(demo.positions[-1])
    assert np.hypot(end[0], end[1]) < 1e-3
    assert end[2] < -0.010
    # The hole the camera found (in the played-back recording) is the one taught.
    found = demo.hole
    assert found is not None
    assert found.distance(taught_hole)[0] < 2e-3


def test_the_skill_learned_from_it_assembles_into_the_true_hole(taught):
    config, _, _, _, path, _ = taught
    skill = Skill.from_demonstration(read_demonstration(path), source={"file": "demo.h5"})
    events = EventBus()
    steps = steps_of(events)
    with ProtocolTwin(config, ASSEMBLY_SCENE, Mode.ASSEMBLE) as twin:
        result = assemble_on_cell(config, skill, make_detector("classical"), 1, events=events)
        truth = hole_poses_now(twin.cell)[1]
        tip = truth.inverse().transform(twin.cell.bolt_pose().position)
        released = not twin.cell.bolt_held
        controller = twin.mxt
    assert result.success, result.message
    assert steps == ["wait_for_bar", "localize", "insert", "hold", "release", "done"]
    assert result.T_base_hole.distance(truth)[0] < 1.5e-3
    # The bolt is really in the twin's true hole 1, let go: 10 mm or more down, on the axis.
    assert released
    assert tip[2] <= -0.010
    assert np.hypot(tip[0], tip[1]) <= 1e-3
    assert controller.sessions >= 1
    assert controller.commands > 1000


def test_hrca_twin_server_serves_a_cell_that_hrca_check_finds_whole(tmp_path):
    """`hrca twin-server` in its own process; `hrca check` on the same cell file finds every
    device working; Ctrl-C stops the server."""
    from typer.testing import CliRunner

    from hrca.cli import app

    path = twin_cell_file(tmp_path)
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), COLUMNS="200")
    server = subprocess.Popen(
        [sys.executable, "-m", "hrca.cli", "twin-server", "--config", str(path), "--seed", "3"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    try:
        said = []
        for line in server.stdout:
            said.append(line)
            if "Ctrl-C" in line:
                break
        printed = "".join(said)
        assert "Ctrl-C" in printed, printed
        for served in ("Mxt", "RDT", "pedal input events", "RealSense recording"):
            assert served in printed, printed
        result = CliRunner().invoke(app, ["check", "--config", str(path)], env={"COLUMNS": "200"})
        assert result.exit_code == 0, result.output
        for device in ("robot", "force_torque", "camera", "pedal", "gripper"):
            assert re.search(rf"│ {device}\s+│ yes", result.output), result.output
    finally:
        server.send_signal(signal.SIGINT)
        rest, _ = server.communicate(timeout=20)
    assert server.returncode == 0, rest
    assert "stopping" in rest


def test_the_twin_refuses_a_cell_file_whose_camera_is_elsewhere(tmp_path):
    path = twin_cell_file(
        tmp_path, **{"position_m = [0.5, -0.26, 0.46]": "position_m = [0.5, -0.25, 0.46]"}
    )
    with pytest.raises(FileFormatError, match=r"camera\.T_base_camera"):
        ProtocolTwin(load_cell_config(path), 0, Mode.ASSEMBLE)


def test_a_port_in_use_is_a_device_error_and_leaves_nothing_bound(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        path = twin_cell_file(tmp_path)
        text = re.sub(r"port = \d+", f"port = {taken.getsockname()[1]}", path.read_text(), count=1)
        path.write_text(text)
        config = load_cell_config(path)
        with pytest.raises(DeviceError, match="cannot serve Mxt"):
            ProtocolTwin(config, 0, Mode.ASSEMBLE)
    pedal_port = config.device("pedal").port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", pedal_port))  # the pedal's listener was closed again
