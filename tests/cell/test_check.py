"""`check_cell` against the fakes: every configured device is connected in turn and
reported on; one that fails does not hide the others; the calibration kept beside the cell
file is checked last (warnings: none kept, another cell file, another tool, and the wrench at
rest off the calibrated tool's weight)."""

import socket
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from rich.console import Console
from typer.testing import CliRunner

from hrca.cell.calibration import (
    CellCalibration,
    CellFileStamp,
    ToolCalibration,
    calibration_path,
    cell_tool_id,
)
from hrca.cell.check import FORCE_TOLERANCE_N, TORQUE_TOLERANCE_NM, check_cell
from hrca.cell.config import load_cell_config
from hrca.cli import app
from hrca.control.admittance import ToolLoad, tool_weight
from hrca.control.tool_calibration import ToolLoadFit
from hrca.geometry import Pose
from hrca.hardware.melfa import abc_to_quaternion

CELL = """
version = 1
[robot]
host = "127.0.0.1"
port = {robot_port}
controller = "CR800"
max_step_m = 0.001
max_step_rad = 0.01
max_lost = 50
joint_limits_deg = [[-230, 230], [-230, 230], [-230, 230], [-230, 230], [-230, 230], [-230, 230]]
[force_torque]
kind = "netft"
host = "127.0.0.1"
port = {ft_port}
rate_hz = 500.0
counts_per_force = 1000000.0
counts_per_torque = 1000000.0
force_range_n = 200.0
torque_range_nm = 4.0
[force_torque.T_tool_sensor]
position_m = [0.0, 0.0, 0.0]
[tool]
mass_kg = 0.0
centre_of_mass_m = [0.0, 0.0, 0.0]
[pedal]
device = "/dev/input/no-such-pedal"
"""


def test_check_reports_each_device(tmp_path, fake_melfa, fake_netft):
    fake_netft.wrench = np.array([0.0, 3.0, 4.0, 0.0, 0.0, 0.0])
    path = tmp_path / "cell.toml"
    path.write_text(CELL.format(robot_port=fake_melfa.port, ft_port=fake_netft.port))
    reports = {report.name: report for report in check_cell(load_cell_config(path))}
    assert list(reports) == ["robot", "force_torque", "camera", "pedal", "gripper", "calibration"]
    robot = reports["robot"]
    assert robot.ok
    assert robot.figures["x_mm"] == pytest.approx(400.0, abs=1e-3)
    assert "tool at (400.0, 0.0, 400.0) mm" in robot.message
    assert not any(
        r["command"] == 1 and r["pose"][:3] != pytest.approx((400, 0, 400))
        for r in fake_melfa.received
    )
    sensor = reports["force_torque"]
    assert sensor.ok
    assert sensor.figures["force_n"] == pytest.approx(5.0, abs=1e-5)
    assert sensor.figures["rate_hz"] > 0
    assert reports["camera"].ok
    assert reports["camera"].message == "not configured"
    pedal = reports["pedal"]
    assert not pedal.ok
    assert "cannot open the pedal /dev/input/no-such-pedal" in pedal.message
    assert reports["gripper"].message == "not configured"
    calibration = reports["calibration"]
    assert calibration.ok
    assert calibration.warning
    assert calibration.message.startswith(f"no calibration file {calibration_path(path)}")


def test_check_reads_the_hand_without_moving_it(tmp_path, fake_melfa, fake_netft):
    path = tmp_path / "cell.toml"
    cell = CELL + "[gripper]\nopen_output = 900\nclose_output = 901\nclosed_input = 901\n"
    path.write_text(cell.format(robot_port=fake_melfa.port, ft_port=fake_netft.port))
    gripper = check_cell(load_cell_config(path))[4]
    assert gripper.ok
    assert gripper.message == "hand with check inputs [901]: not closed"
    assert fake_melfa.outputs == {}


def closed_udp_port():
    """A UDP port on the loopback with nothing listening (datagrams to it are refused)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


LONG_PEDAL = "/dev/input/by-id/usb-PCsensor_FootSwitch_with_a_long_name-event-kbd"


def test_a_refused_sensor_gets_a_hint_and_nothing_is_logged_outside_the_report(
    tmp_path, fake_melfa, capfd
):
    port = closed_udp_port()
    path = tmp_path / "cell.toml"
    path.write_text(CELL.format(robot_port=fake_melfa.port, ft_port=port))
    sensor = check_cell(load_cell_config(path))[1]
    assert not sensor.ok
    hint = (
        f"connection refused: is the Net F/T at 127.0.0.1:{port} on, and is its RDT interface "
        "enabled (the sensor's web page)?"
    )
    assert hint in sensor.message
    assert sensor.message.count("connection refused") == 1  # the log line is not repeated
    assert capfd.readouterr().err == ""


def test_hrca_check_prints_one_table_and_cuts_nothing(tmp_path, fake_melfa):
    port = closed_udp_port()
    path = tmp_path / "cell.toml"
    cell = CELL.format(robot_port=fake_melfa.port, ft_port=port)
    path.write_text(cell.replace("/dev/input/no-such-pedal", LONG_PEDAL))
    narrow = CliRunner().invoke(app, ["check", "--config", str(path)], env={"COLUMNS": "80"})
    assert narrow.exit_code == 1
    lines = narrow.output.splitlines()
    top = next(i for i, line in enumerate(lines) if line.startswith("┏"))
    title, table = lines[:top], lines[top:]
    assert "".join(title).replace(" ", "") == f"Devicesof{path}"  # wrapped, not cut
    assert all(line[:1] in "┏┃┡│└" for line in table)  # and nothing else
    assert table[-1].startswith("└")
    assert "…" not in narrow.output
    cells = "".join(line.split("│")[3] for line in table if line.startswith("│"))
    message = cells.replace(" ", "")  # as wrapped and folded into the column
    assert f"cannotopenthepedal{LONG_PEDAL}:" in message
    assert f"istheNetF/Tat127.0.0.1:{port}on" in message


#: The stored load of the tests below: 1 kg, its centre of mass 1 cm along x and 5 cm along
#: z of the sensor, and the sensor's bias then.
MASS, COM = 1.0, np.array([0.01, 0.0, 0.05])
BIAS = np.array([0.5, -0.3, 1.0, 0.02, -0.01, 0.005])
#: What the sensor reads at rest with the fake's tool (tool z down: the fake robot's A = π):
#: the weight along +z of the sensor, 9.81 N, and its torque c × f = (0, −0.0981, 0) N·m.
AT_REST = np.array([0.0, 0.0, 9.81, 0.0, -0.0981, 0.0]) + BIAS


def store(path, tool_id=None, stamp=None, measured="2026-12-20T09:00:00+00:00"):
    """A calibration beside the cell file `path` with the load above (for its tool now)."""
    config = load_cell_config(path)
    readings = SimpleNamespace(
        T_base_tool=[Pose([0.4, 0.0, 0.4], [0.0, 1.0, 0.0, 0.0])] * 3,
        q_base_sensor=np.tile([0.0, 1.0, 0.0, 0.0], (3, 1)),
        wrenches=np.tile(AT_REST, (3, 1)),
    )
    fit = ToolLoadFit(ToolLoad(MASS, COM), BIAS, 0.01, 0.001)
    tool = ToolCalibration.from_fit(
        fit,
        readings,
        tool_id or cell_tool_id(config),
        stamp or CellFileStamp.of(path),
        measured,
    )
    CellCalibration(tool).save(calibration_path(path))


def calibration_row(path):
    return check_cell(load_cell_config(path))[-1]


def test_a_calibration_that_fits_gives_no_warning(tmp_path, fake_melfa, fake_netft):
    fake_netft.wrench = AT_REST + np.array([0.5, 0.0, -0.5, 0.0, 0.03, 0.0])  # within the tolerance
    path = tmp_path / "cell.toml"
    path.write_text(CELL.format(robot_port=fake_melfa.port, ft_port=fake_netft.port))
    store(path)
    row = calibration_row(path)
    assert row.ok, row.message
    assert not row.warning, row.message
    assert "tool 2026-12-20T09:00:00+00:00" in row.message
    assert row.figures["force_error_n"] == pytest.approx(np.hypot(0.5, 0.5), abs=1e-4)
    assert row.figures["torque_error_nm"] == pytest.approx(0.03, abs=1e-4)


def test_a_changed_load_is_measured_at_rest(tmp_path, fake_melfa, fake_netft):
    heavier = AT_REST + np.array([0.0, 0.0, 0.3 * 9.81, 0.0, -0.3 * 0.0981, 0.0])  # 0.3 kg more
    fake_netft.wrench = heavier
    path = tmp_path / "cell.toml"
    path.write_text(CELL.format(robot_port=fake_melfa.port, ft_port=fake_netft.port))
    store(path)
    row = calibration_row(path)
    assert row.ok
    assert row.warning
    assert row.figures["force_error_n"] == pytest.approx(0.3 * 9.81, abs=1e-4)
    assert row.figures["force_error_n"] > FORCE_TOLERANCE_N
    assert "the tool (or its load) changed; calibrate again" in row.message
    shifted = AT_REST + np.array(
        [0.0, 0.0, 0.0, 0.0, -2.5 * TORQUE_TOLERANCE_NM, 0.0]
    )  # the CoM moved
    fake_netft.wrench = shifted
    row = calibration_row(path)
    assert row.warning
    assert "the tool (or its load) changed" in row.message
    assert row.figures["torque_error_nm"] == pytest.approx(2.5 * TORQUE_TOLERANCE_NM, abs=1e-4)


def test_a_changed_cell_file_and_a_changed_tool_are_warned_of(tmp_path, fake_melfa, fake_netft):
    fake_netft.wrench = AT_REST
    path = tmp_path / "cell.toml"
    cell = CELL.format(robot_port=fake_melfa.port, ft_port=fake_netft.port)
    path.write_text(cell)
    store(path)
    path.write_text(cell.replace("max_lost = 50", "max_lost = 40"))  # the tool's table as it was
    row = calibration_row(path)
    assert row.warning
    assert "tool calibrated 2026-12-20T09:00:00+00:00 with another cell file" in row.message
    assert "the tool changed" not in row.message
    path.write_text(cell.replace("[tool]\n", '[tool]\nname = "gripper B"\n'))
    row = calibration_row(path)
    assert "the tool changed since its load was calibrated" in row.message
    assert "'gripper B' now, by name" in row.message


def test_without_the_robot_nothing_is_measured(tmp_path, fake_netft):
    port = closed_udp_port()
    path = tmp_path / "cell.toml"
    path.write_text(CELL.format(robot_port=port, ft_port=fake_netft.port))
    store(path)
    reports = check_cell(load_cell_config(path))
    assert not reports[0].ok
    assert reports[-1].ok
    assert not reports[-1].warning
    assert reports[-1].figures == {}


def test_hrca_check_shows_a_warning_in_yellow_and_passes(
    tmp_path, fake_melfa, fake_netft, monkeypatch
):
    terminal = Console(markup=False, force_terminal=True, color_system="standard", width=200)
    monkeypatch.setattr("hrca.cli.cell.console", terminal)  # colours, as on a terminal
    path = tmp_path / "cell.toml"
    cell = CELL.format(robot_port=fake_melfa.port, ft_port=fake_netft.port)
    path.write_text(cell.split("[pedal]")[0])  # every device works
    result = CliRunner().invoke(app, ["check", "--config", str(path)])
    assert result.exit_code == 0, result.output
    row = next(line for line in result.output.splitlines() if "calibration" in line)
    assert "\x1b[33mwarn" in row  # yellow
    assert "no calibration file" in result.output


def test_hrca_calibrate_tool_on_the_fakes_then_check_finds_it_fits(
    tmp_path, fake_melfa, fake_netft
):
    """Through the real drivers: the fake sensor reads the weight of a 1 kg tool (and the
    bias) at whatever orientation the fake robot was last commanded to."""
    running = threading.Event()
    running.set()

    def weigh() -> None:
        load = np.concatenate(([MASS], COM))
        while running.is_set():
            q_base_tool = abc_to_quaternion(fake_melfa.pose[3:6])
            fake_netft.wrench = tool_weight(load, q_base_tool, [1.0, 0.0, 0.0, 0.0]) + BIAS
            time.sleep(0.001)

    thread = threading.Thread(target=weigh, daemon=True)
    thread.start()
    try:
        path = tmp_path / "cell.toml"
        path.write_text(CELL.format(robot_port=fake_melfa.port, ft_port=fake_netft.port))
        args = ["calibrate", "tool", "--config", str(path), "--yes", "--poses", "3"]
        args += ["--angle-deg", "10", "--settle", "0.2"]
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 0, result.output
        tool = CellCalibration.for_cell(path).tool
        # measured: 4e-8 kg, 1e-8 m, 7e-7 N·m off (float32 poses in Mxt, RDT counts)
        assert tool.mass == pytest.approx(MASS, abs=1e-4)
        np.testing.assert_allclose(tool.centre_of_mass, COM, atol=1e-5)
        np.testing.assert_allclose(tool.bias, BIAS, atol=1e-4)
        assert tool.tool_id_source == "fingerprint"
        assert tool.cell_file.sha256 == CellFileStamp.of(path).sha256
        assert fake_melfa.pose[:3] == pytest.approx([400.0, 0.0, 400.0], abs=1e-3)  # stayed
        row = calibration_row(path)
        assert row.ok
        assert not row.warning, row.message
        assert row.figures["force_error_n"] < 0.1
    finally:
        running.clear()
        thread.join()
