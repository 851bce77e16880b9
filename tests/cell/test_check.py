"""`check_cell` against the fakes: every configured device is connected in turn and
reported on; one that fails does not hide the others."""

import socket

import numpy as np
import pytest
from typer.testing import CliRunner

from hrca.cell.check import check_cell
from hrca.cell.config import load_cell_config
from hrca.cli import app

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
    assert list(reports) == ["robot", "force_torque", "camera", "pedal", "gripper"]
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


def test_check_reads_the_hand_without_moving_it(tmp_path, fake_melfa, fake_netft):
    path = tmp_path / "cell.toml"
    cell = CELL + "[gripper]\nopen_output = 900\nclose_output = 901\nclosed_input = 901\n"
    path.write_text(cell.format(robot_port=fake_melfa.port, ft_port=fake_netft.port))
    gripper = check_cell(load_cell_config(path))[-1]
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
