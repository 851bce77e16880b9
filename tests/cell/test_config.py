"""The cell file: the example loads, devices and the KTC are built from it, and each kind of
bad field is refused with its name, what was expected and what was given."""

from pathlib import Path

import numpy as np
import pytest

from hrca.cell.config import load_cell_config
from hrca.cell.devices import build_controller, build_devices
from hrca.control.admittance import ControlFrame, KTCGains
from hrca.errors import FileFormatError
from hrca.hardware.melfa import ControllerType, MelfaRobot
from hrca.hardware.melfa_config import MelfaConfig
from hrca.hardware.melfa_hand import HandSignals, MelfaGripper
from hrca.hardware.netft import NetFTSensor
from hrca.hardware.netft_config import NetFTConfig
from hrca.hardware.realsense import RealSenseCamera

EXAMPLE = Path(__file__).parents[2] / "configs" / "cell.example.toml"


def write(tmp_path: Path, old: str, new: str) -> Path:
    text = EXAMPLE.read_text()
    assert old in text, old
    path = tmp_path / "cell.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_the_example_loads_and_builds(monkeypatch):
    config = load_cell_config(EXAMPLE)
    robot = config.device("robot")
    assert isinstance(robot, MelfaConfig)
    assert robot.controller is ControllerType.CR800
    assert robot.joint_limits[0] == pytest.approx((-np.radians(240), np.radians(240)))
    sensor = config.device("force_torque")
    assert isinstance(sensor, NetFTConfig)
    np.testing.assert_allclose(sensor.T_tool_sensor.position, [0, 0, -0.12])
    assert config.tool.mass == 0.95
    assert config.ktc == KTCGains(frame=ControlFrame.BASE)
    assert config.safety.max_age == 0.02
    assert config.device("camera").serial == "123456789012"
    assert config.device("pedal").key == "KEY_B"
    assert config.device("gripper").signals == HandSignals(900, 901, 900, 901, 2.0)
    # Built by kind, in role order; the pedal's device is not there, so it is stubbed.
    monkeypatch.setattr("hrca.hardware.pedal.EvdevPedal.open", lambda *a: "pedal")
    devices = build_devices(config)
    assert isinstance(devices.robot, MelfaRobot)
    assert devices.robot.period == 0.0035
    assert isinstance(devices.sensor, NetFTSensor)
    assert isinstance(devices.camera, RealSenseCamera)
    assert devices.camera.serial == "123456789012"
    assert devices.pedal == "pedal"
    assert isinstance(devices.gripper, MelfaGripper)
    assert devices.gripper.signals is config.device("gripper").signals
    controller = build_controller(devices, config.ktc, config.safety, config.tool)
    assert controller.period == 0.0035


def test_optional_sections_and_relative_recordings(tmp_path):
    text = EXAMPLE.read_text()
    text = text.replace('serial = "123456789012"', 'recording = "rec/session.db3"')
    text = text[: text.index("[pedal]")] + text[text.index("[ktc]") :]
    path = tmp_path / "cell.toml"
    path.write_text(text)
    config = load_cell_config(path)
    assert config.device("pedal") is None
    assert config.device("gripper") is None
    devices = build_devices(config)
    assert devices.pedal is None
    assert devices.gripper is None
    assert config.device("camera").recording == tmp_path / "rec" / "session.db3"


def test_a_kind_names_the_driver_that_reads_the_table(tmp_path):
    path = write(tmp_path, "[robot]\n", '[robot]\nkind = "ur5"\n')
    with pytest.raises(
        FileFormatError, match=r"robot\.kind: expected one of \['melfa'\], got 'ur5'"
    ):
        load_cell_config(path)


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
            "robot.max_step_m: expected a finite number > 0 and ≤ 0.0035 (1 m/s at the 3.5 ms "
            "cycle of a CR800), got -1",
        ),
        (
            "max_step_m = 0.001",
            "max_step_m = 5.0",
            "robot.max_step_m: expected a finite number > 0 and ≤ 0.0035 (1 m/s at the 3.5 ms "
            "cycle of a CR800), got 5.0",
        ),
        (
            'controller = "CR800"          # "CR800" (3.5 ms cycle) or "Q" (7.1 ms)\n'
            "max_step_m = 0.001",
            'controller = "Q"\nmax_step_m = 0.0075',
            "robot.max_step_m: expected a finite number > 0 and ≤ 0.0071 (1 m/s at the 7.1 ms "
            "cycle of a Q), got 0.0075",
        ),
        (
            "max_step_rad = 0.01",
            "max_step_rad = 1.0",
            "robot.max_step_rad: expected a finite number > 0 and ≤ 0.0109956 (3.14 rad/s at",
        ),
        (
            "max_joint_step_rad = 0.01",
            "max_joint_step_rad = 0.5",
            "robot.max_joint_step_rad: expected a finite number > 0 and ≤ 0.0109956",
        ),
        (
            "max_lost = 5 ",
            "max_lost = 500 ",
            "robot.max_lost: expected an integer in 1…100, got 500",
        ),
        ('host = "192.168.0.20"', "host = 20", "robot.host: expected a non-empty string, got 20"),
        ('host = "192.168.0.20"\n', "", "robot.host: expected a value (the field is required)"),
        (
            "joint_limits_deg = [[-240, 240], ",
            "joint_limits_deg = [",
            "robot.joint_limits_deg: expected an array of 6 × 2",
        ),
        (
            "[-240, 240]",
            "[240, -240]",
            "robot.joint_limits_deg: expected J1 as [lower, upper] [deg] with lower < upper, "
            "within ±360°, got [240.0, -240.0]",
        ),
        (
            "[-360, 360]]",
            "[-720, 360]]",
            "robot.joint_limits_deg: expected J6 as [lower, upper] [deg] with lower < upper, "
            "within ±360°, got [-720.0, 360.0]",
        ),
        (
            'kind = "netft"',
            'kind = "ati"',
            "force_torque.kind: expected one of ['controller', 'netft'], got 'ati'",
        ),
        (
            "counts_per_force = 1000000.0",
            "counts_per_force = true",
            "force_torque.counts_per_force: expected a finite number",
        ),
        (
            "quaternion_wxyz = [1.0, 0.0, 0.0, 0.0]",
            "quaternion_wxyz = [0.0, 0.0, 0.0, 0.0]",
            "force_torque.T_tool_sensor.quaternion_wxyz must be a unit quaternion (w, x, y, z), "
            "norm 1 ± 0.001; got [0.0, 0.0, 0.0, 0.0] with norm 0",
        ),
        (
            "quaternion_wxyz = [1.0, 0.0, 0.0, 0.0]",
            "quaternion_wxyz = [2.0, 0.0, 0.0, 0.0]",
            "force_torque.T_tool_sensor.quaternion_wxyz must be a unit quaternion (w, x, y, z), "
            "norm 1 ± 0.001; got [2.0, 0.0, 0.0, 0.0] with norm 2",
        ),
        (
            "quaternion_wxyz = [0.0, 0.70710678, 0.70710678, 0.0]",
            "quaternion_wxyz = [0.0, 0.7, 0.7, 0.0]",
            "camera.T_base_camera.quaternion_wxyz must be a unit quaternion (w, x, y, z), norm 1 "
            "± 0.001; got [0.0, 0.7, 0.7, 0.0] with norm 0.989949",
        ),
        (
            "rate_hz = 1000.0",
            "rate_hz = 1e6",
            "force_torque.rate_hz: expected a finite number ≥ 10 and ≤ 10000 [Hz], got 1000000.0",
        ),
        (
            "force_range_n = 200.0",
            "force_range_n = 2e5",
            "force_torque.force_range_n: expected a finite number > 0 and ≤ 10000 [N], got",
        ),
        (
            "torque_range_nm = 4.0",
            "torque_range_nm = inf",
            "force_torque.torque_range_nm: expected a finite number > 0 and ≤ 1000 [N·m], got inf",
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
        (
            "timeout_s = 2.0",
            "timeout_s = 3600.0",
            "gripper.timeout_s: expected a finite number > 0 and ≤ 30 [s], got 3600.0",
        ),
        (
            "debounce_s = 0.05",
            "debounce_s = 5.0",
            "pedal.debounce_s: expected a finite number > 0 and ≤ 1 [s], got 5.0",
        ),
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
        (
            "[[0.15, -0.6, 0.02], [0.85, 0.6, 0.9]]",
            "[[0.15, -0.6, 0.02], [0.85, 0.6, 900.0]]",
            "safety.workspace: expected [lower corner, upper corner] [m] with lower < upper, "
            "within ±2 m of the base, got [[0.15, -0.6, 0.02], [0.85, 0.6, 900.0]]",
        ),
        (
            "speed = 0.25",
            "speed = 250.0",
            "safety.speed: expected a finite number > 0 and ≤ 1 [m/s], got 250.0",
        ),
        (
            "angular_speed = 1.0",
            "angular_speed = 10.0",
            "safety.angular_speed: expected a finite number > 0 and ≤ 3.14159 [rad/s], got 10.0",
        ),
        (
            "angular_acceleration = 8.0",
            "angular_acceleration = 800.0",
            "safety.angular_acceleration: expected a finite number > 0 and ≤ 50 [rad/s²], got",
        ),
        (
            "acceleration = 2.0\n",
            "acceleration = 20.0\n",
            "safety.acceleration: expected a finite number > 0 and ≤ 10 [m/s²], got 20.0",
        ),
        (
            "force_limit = 140.0",
            "force_limit = 1400.0",
            "safety.force_limit: expected a finite number > 0 and ≤ 300 [N], got 1400.0",
        ),
        (
            "torque_limit = 15.0",
            "torque_limit = 150.0",
            "safety.torque_limit: expected a finite number > 0 and ≤ 50 [N·m], got 150.0",
        ),
        (
            "max_age = 0.02",
            "max_age = 2.0",
            "safety.max_age: expected a finite number > 0 and ≤ 0.1 [s], got 2.0",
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


def test_a_cell_file_that_is_not_utf8_is_a_format_error(tmp_path):
    # Found by fuzz/cell_file.py: a byte that is no UTF-8 raised UnicodeDecodeError.
    path = tmp_path / "cell.toml"
    path.write_bytes(EXAMPLE.read_bytes().replace(b"192.168.0.20", b"192.168.\xa1.20"))
    with pytest.raises(FileFormatError, match=r"cell\.toml: not UTF-8 text.*0xa1"):
        load_cell_config(path)
