"""The cell file: the example loads, devices and the KTC are built from it, and each kind of
bad field is refused with its name, what was expected and what was given."""

from pathlib import Path

import numpy as np
import pytest

from hrca.control.admittance import ControlFrame, KTCGains
from hrca.errors import FileFormatError
from hrca.hardware.cell_config import (
    build_camera,
    build_controller,
    build_gripper,
    build_robot,
    build_sensor,
    load_cell_config,
)
from hrca.hardware.melfa import ControllerType, MelfaRobot
from hrca.hardware.melfa_hand import HandSignals, MelfaGripper
from hrca.hardware.netft import NetFTSensor

EXAMPLE = Path(__file__).parents[2] / "configs" / "cell.example.toml"


def write(tmp_path: Path, old: str, new: str) -> Path:
    text = EXAMPLE.read_text()
    assert old in text, old
    path = tmp_path / "cell.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_the_example_loads_and_builds():
    config = load_cell_config(EXAMPLE)
    assert config.robot.controller is ControllerType.CR800
    assert config.robot.joint_limits[0] == pytest.approx((-np.radians(240), np.radians(240)))
    assert config.force_torque.kind == "netft"
    np.testing.assert_allclose(config.force_torque.T_tool_sensor.position, [0, 0, -0.12])
    assert config.tool.load().mass == 0.95
    assert config.ktc == KTCGains(frame=ControlFrame.BASE)
    assert config.safety.max_age == 0.02
    assert config.camera.serial == "123456789012"
    assert config.pedal.key == "KEY_B"
    assert config.gripper == HandSignals(900, 901, 900, 901, 2.0)
    robot = build_robot(config)
    assert isinstance(robot, MelfaRobot)
    assert robot.period == 0.0035
    assert isinstance(build_sensor(config), NetFTSensor)
    assert build_camera(config).serial == "123456789012"
    assert build_controller(config).period == 0.0035
    gripper = build_gripper(config, robot)
    assert isinstance(gripper, MelfaGripper)
    assert gripper.signals is config.gripper


def test_optional_sections_and_relative_recordings(tmp_path):
    text = EXAMPLE.read_text()
    text = text.replace('serial = "123456789012"', 'recording = "rec/session.db3"')
    text = text[: text.index("[pedal]")] + text[text.index("[ktc]") :]
    path = tmp_path / "cell.toml"
    path.write_text(text)
    config = load_cell_config(path)
    assert config.pedal is None
    assert config.gripper is None
    assert build_gripper(config, build_robot(config)) is None
    assert config.camera.recording == tmp_path / "rec" / "session.db3"


def test_a_controller_sensor_needs_its_port(tmp_path):
    path = write(tmp_path, 'kind = "netft"', 'kind = "controller"')
    path.write_text(path.read_text().replace("port = 49152\n", ""))
    with pytest.raises(FileFormatError, match=r"force_torque\.port: expected a value"):
        load_cell_config(path)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("version = 1", "version = 2", "version: expected 1, got 2"),
        (
            'controller = "CR800"',
            'controller = "CR900"',
            "robot.controller: expected one of 'CR800', 'Q', got 'CR900'",
        ),
        ("port = 10000", "port = 70000", "robot.port: expected an integer in 1…65535, got 70000"),
        (
            "max_step_m = 0.001",
            "max_step_m = -1",
            "robot.max_step_m: expected a finite number > 0, got -1",
        ),
        ('host = "192.168.0.20"', "host = 20", "robot.host: expected a non-empty string, got 20"),
        ('host = "192.168.0.20"\n', "", "robot.host: expected a value (the field is required)"),
        (
            "joint_limits_deg = [[-240, 240], ",
            "joint_limits_deg = [",
            "robot.joint_limits_deg: expected an array of 6 × 2",
        ),
        ("[-240, 240]", "[240, -240]", "robot.joint_limits_deg: expected [lower, upper] pairs"),
        (
            'kind = "netft"',
            'kind = "ati"',
            "force_torque.kind: expected one of 'netft', 'controller', got 'ati'",
        ),
        (
            "counts_per_force = 1000000.0",
            "counts_per_force = true",
            "force_torque.counts_per_force: expected a finite number",
        ),
        (
            "quaternion_wxyz = [1.0, 0.0, 0.0, 0.0]",
            "quaternion_wxyz = [0.0, 0.0, 0.0, 0.0]",
            "force_torque.T_tool_sensor.quaternion_wxyz: expected a non-zero quaternion",
        ),
        (
            "mass_kg = 0.95",
            'mass_kg = "heavy"',
            "tool.mass_kg: expected a finite number ≥ 0, got 'heavy'",
        ),
        (
            "fps = 30",
            'fps = 30\nrecording = "x.db3"',
            "camera.serial: expected either serial or recording",
        ),
        ('key = "KEY_B"', 'key = "B"', "pedal.key: expected an evdev key name"),
        ("grab = true", "grab = 1", "pedal.grab: expected true or false, got 1"),
        ("close_output = 901", "close_output = 1.5", "gripper.close_output: expected a signal"),
        ("close_output = 901", "close_output = 930", "gripper: open and close outputs must be"),
        ("timeout_s = 2.0", "timeout_s = 0", "gripper.timeout_s: expected a finite number > 0"),
        ("opened_input = 900", "opened_inpt = 900", "gripper.opened_inpt: expected no such"),
        (
            'frame = "base"',
            'frame = "world"',
            "ktc.frame: expected one of 'base', 'tool', got 'world'",
        ),
        (
            "dofs = [true, true, true, true, true, true]",
            "dofs = [1, 1, 1, 1, 1, 1]",
            "ktc.dofs: expected 6 booleans",
        ),
        (
            "cutoff_hz = 15.0",
            "cutoff_hz = -3",
            "ktc.cutoff_hz: expected a number > 0 [Hz] or 'none'",
        ),
        ("stiffness = [2000.0,", "stiffness = [-2000.0,", "ktc: stiffness must be > 0"),
        (
            "[[0.15, -0.6, 0.02], [0.85, 0.6, 0.9]]",
            "[[0.85, -0.6, 0.02], [0.15, 0.6, 0.9]]",
            "safety.workspace: expected [lower corner, upper corner]",
        ),
        ("speed = 0.25", "speeed = 0.25", "safety.speeed: expected no such field (misspelt?)"),
        ("[tool]", "[tools]\n[tool]", "tools: expected no such field"),
        ("version = 1", "version = 1\nversion = 1", "not valid TOML"),
    ],
)
def test_bad_fields_are_named(tmp_path, old, new, message):
    with pytest.raises(FileFormatError, match=r"cell\.toml: ") as error:
        load_cell_config(write(tmp_path, old, new))
    assert message in str(error.value)


def test_a_missing_file():
    with pytest.raises(FileFormatError, match="cannot read the cell file"):
        load_cell_config("/nonexistent/cell.toml")
