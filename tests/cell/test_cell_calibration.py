"""The cell's calibration file: its layout, its checks, the tool-load calibration in the twin,
which tool load a session uses, and the commands that write and show it."""

import json
from types import SimpleNamespace

import cv2
import mujoco
import numpy as np
import pytest
from typer.testing import CliRunner

from hrca.cell.calibration import (
    BiasCalibration,
    CameraCalibration,
    CellCalibration,
    CellFileStamp,
    ToolCalibration,
    calibrate_tool,
    calibration_path,
    cell_tool_id,
    session_tool,
)
from hrca.cell.check import check_calibration
from hrca.cell.config import load_cell_config
from hrca.cell.devices import CellDevices
from hrca.cell.twin.devices import twin_devices
from hrca.cli import app
from hrca.control.admittance import GRAVITY, SafetyLimits
from hrca.control.tool_calibration import calibration_tilts, fit_tool_load, tilted_poses
from hrca.errors import FileFormatError, HrcaError, InvalidInputError
from hrca.geometry import Pose, quat_angle, quat_exp, quat_to_matrix
from hrca.randomness import Stream, stream
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell, SimClock
from hrca.sim.ft_sensor import ForceTorqueModel, SimForceTorqueSensor
from hrca.sim.model import BoardPlate, cell_model, paint_board
from hrca.sim.robot import SimRobot
from hrca.vision.calibration import CharucoBoard

CELL = """
version = 1
[robot]
host = "127.0.0.1"
port = 10000
controller = "CR800"
max_step_m = 0.001
max_step_rad = 0.01
max_lost = 50
joint_limits_deg = [[-230, 230], [-230, 230], [-230, 230], [-230, 230], [-230, 230], [-230, 230]]
[force_torque]
kind = "netft"
host = "127.0.0.1"
port = 49152
rate_hz = 500.0
counts_per_force = 1000000.0
counts_per_torque = 1000000.0
force_range_n = 200.0
torque_range_nm = 4.0
[force_torque.T_tool_sensor]
position_m = [0.0, 0.0, -0.12]
[tool]
{tool}
[camera]
serial = "123456789012"
[camera.T_base_camera]
position_m = [0.55, 0.0, 0.85]
quaternion_wxyz = [0.0, 0.70710678, 0.70710678, 0.0]
"""
WITH_MASS = 'name = "gripper A"\nmass_kg = 0.95\ncentre_of_mass_m = [0.0, 0.0, 0.06]'


def write_cell(tmp_path, tool=WITH_MASS):
    path = tmp_path / "cell.toml"
    path.write_text(CELL.format(tool=tool))
    return path


def tool_entry(tool_id=("gripper A", "name"), stamp=None, mass=1.2, measured=None):
    """A tool entry from exact synthetic readings at three tilts."""
    tilts = calibration_tilts(3, 0.4)
    poses = tilted_poses(Pose([0.4, 0.0, 0.3], [0.0, 1.0, 0.0, 0.0]), tilts)
    q = np.array([p.quaternion for p in poses])
    com, bias = np.array([0.01, -0.02, 0.05]), np.array([0.3, -0.2, 1.0, 0.01, 0.02, -0.03])
    weight = mass * np.einsum("kji,j->ki", quat_to_matrix(q), GRAVITY)
    wrenches = np.hstack((weight, np.cross(com, weight))) + bias
    fit = fit_tool_load(q, wrenches)
    readings = SimpleNamespace(T_base_tool=poses, q_base_sensor=q, wrenches=wrenches)
    return ToolCalibration.from_fit(fit, readings, tool_id, stamp, measured)


def full_calibration(tmp_path):
    cell = write_cell(tmp_path)
    stamp = CellFileStamp.of(cell)
    tool = tool_entry(stamp=stamp)
    bias = BiasCalibration(tool.measured, tool.bias.copy(), tool.T_base_tool[0], stamp)
    camera = CameraCalibration(
        "2026-12-01T08:00:00+00:00",
        Pose([0.55, 0.0, 0.85], [0.0, 0.70710678, 0.70710678, 0.0]),
        "charuco",
        ({"image": "view_0.png", "corners": 40},),
        {"rms_reprojection_px": 0.21},
        stamp,
    )
    return cell, CellCalibration(tool, bias, camera)


def test_the_file_lies_beside_the_cell_file(tmp_path):
    assert calibration_path("configs/cell.toml").as_posix() == "configs/cell.calibration.json"
    assert calibration_path(tmp_path / "a.b.toml") == tmp_path / "a.b.calibration.json"


def test_a_fit_of_exact_readings_has_no_residual_and_a_disturbed_one_does():
    tool = tool_entry()
    assert tool.mass == pytest.approx(1.2, abs=1e-9)
    np.testing.assert_allclose(tool.centre_of_mass, [0.01, -0.02, 0.05], atol=1e-9)
    np.testing.assert_allclose(tool.bias, [0.3, -0.2, 1.0, 0.01, 0.02, -0.03], atol=1e-9)
    assert tool.rms_force < 1e-9
    assert tool.rms_torque < 1e-9
    pushed = tool.wrenches.copy()
    pushed[1, 0] += 3.0  # someone leant on it at one pose
    assert fit_tool_load(tool.q_base_sensor, pushed).rms_force > 0.5


def test_calibration_tilts_are_distinct_and_at_least_three():
    tilts = calibration_tilts(6, 0.4)
    assert tilts.shape == (6, 3)
    np.testing.assert_allclose(np.linalg.norm(tilts[1:], axis=1), 0.4, atol=1e-12)
    np.testing.assert_allclose(tilts[:, 2], 0.0, atol=1e-12)  # about horizontal axes
    gaps = np.linalg.norm(tilts[:, None] - tilts[None], axis=2)[np.triu_indices(6, 1)]
    assert gaps.min() > 0.3
    with pytest.raises(InvalidInputError, match="≥ 3 poses, got 2"):
        calibration_tilts(2, 0.4)


def test_a_calibration_round_trips_through_its_file(tmp_path):
    cell, calibration = full_calibration(tmp_path)
    path = calibration_path(cell)
    calibration.save(path)
    loaded = CellCalibration.for_cell(cell)
    assert loaded.to_dict() == calibration.to_dict()
    assert json.loads(path.read_text())["format"] == "hrca.cell.calibration"
    assert loaded.tool.cell_file.sha256 == CellFileStamp.of(cell).sha256
    assert CellCalibration.for_cell(tmp_path / "other.toml") is None


def test_for_session_is_json_and_round_trips(tmp_path):
    _, calibration = full_calibration(tmp_path)
    session = calibration.for_session()
    assert json.loads(json.dumps(session, allow_nan=False)) == session
    assert session["tool"]["mass_kg"] == calibration.tool.mass
    assert session["tool"]["tool_id"] == "gripper A"
    assert session["tool"]["measured"] == calibration.tool.measured
    assert session["camera"]["measured"] == "2026-12-01T08:00:00+00:00"
    T = Pose.from_dict(session["camera"]["T_base_camera"])
    assert T.distance(calibration.camera.T_base_camera) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert CellCalibration().for_session()["tool"] is None


@pytest.mark.parametrize(
    ("change", "named"),
    [
        (lambda d: d["tool"].update(mass_kg=-1.0), "tool.mass_kg must be ≥ 0"),
        (lambda d: d["tool"].pop("residual"), "tool.residual is missing"),
        (lambda d: d["tool"].update(measured="yesterday"), "tool.measured must be an ISO 8601"),
        (
            lambda d: d["tool"].update(measured="2026-12-22T11:00:00+01:00"),
            "tool.measured must be an ISO 8601 date in UTC",
        ),
        (
            lambda d: d["tool"]["poses"][1].update(q_base_sensor_wxyz=[2.0, 0, 0, 0]),
            r"tool.poses\[1\].q_base_sensor_wxyz must be a unit quaternion",
        ),
        (
            lambda d: d["tool"]["poses"][2].update(wrench_n_nm=[0.0] * 5),
            r"tool.poses\[2\].wrench_n_nm must have shape \(6,\)",
        ),
        (lambda d: d["tool"].update(poses=d["tool"]["poses"][:2]), "tool.poses must be a list"),
        (lambda d: d["tool"].update(tool_id_source="guess"), "tool.tool_id_source must be one"),
        (lambda d: d["bias"].update(bias_n_nm=[0.0, "x"]), "bias.bias_n_nm must be numeric"),
        (lambda d: d["camera"].update(method="tape measure"), "camera.method must be one of"),
        (lambda d: d["camera"]["residual"].update(rms=None), "camera.residual.rms must be"),
        (lambda d: d["camera"]["cell_file"].update(sha256="abc"), "camera.cell_file.sha256"),
        (lambda d: d.update(tools={}), "unknown field 'tools'"),
        (lambda d: d.update(version=2), "version 2 of hrca.cell.calibration"),
    ],
)
def test_a_bad_field_is_named(tmp_path, change, named):
    cell, calibration = full_calibration(tmp_path)
    document = calibration.to_dict()
    change(document)
    path = calibration_path(cell)
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match=named):
        CellCalibration.load(path)


def test_the_tool_id_is_the_name_else_a_fingerprint_of_the_tool_table(tmp_path):
    named = load_cell_config(write_cell(tmp_path))
    assert cell_tool_id(named) == ("gripper A", "name")
    plain = load_cell_config(write_cell(tmp_path, "mass_kg = 0.95\ncentre_of_mass_m = [0, 0, 0]"))
    tool_id, source = cell_tool_id(plain)
    assert source == "fingerprint"
    assert tool_id.startswith("sha256:")
    assert len(tool_id) == 23
    heavier = load_cell_config(write_cell(tmp_path, "mass_kg = 1.5\ncentre_of_mass_m = [0, 0, 0]"))
    assert cell_tool_id(heavier)[0] != tool_id


def test_the_cell_files_tool_wins_else_the_calibrated_one_of_the_same_tool(tmp_path):
    calibration = CellCalibration(tool_entry(("gripper A", "name")))
    config = load_cell_config(write_cell(tmp_path))
    load, source = session_tool(config, calibration)
    assert (load.mass, source) == (0.95, "cell file")
    config = load_cell_config(write_cell(tmp_path, 'name = "gripper A"'))
    assert config.tool is None
    load, source = session_tool(config, calibration)
    assert load.mass == calibration.tool.mass
    assert source == f"calibration of {calibration.tool.measured}"
    other = load_cell_config(write_cell(tmp_path, 'name = "gripper B"'))
    with pytest.raises(HrcaError, match="of tool 'gripper A', the cell file's tool is now"):
        session_tool(other, calibration)
    with pytest.raises(HrcaError, match="no tool load is calibrated"):
        session_tool(config, None)


def test_the_tool_load_measured_in_the_twin_matches_its_ground_truth():
    cell = SimCell.from_seed(0)
    robot = SimRobot(cell)
    exact = SimForceTorqueSensor(cell, stream(0, Stream.FT_NOISE), ForceTorqueModel.ideal())
    devices = CellDevices(SimClock(cell), robot, exact)
    with devices:
        cell.advance(0.1)
        start = robot.state().tool
        tool, bias = calibrate_tool(
            devices, ("twin", "twin"), None, SafetyLimits(), 4, 0.4, settle=0.3, samples=20
        )
        end = robot.state().tool
    assert tool.mass == pytest.approx(cell.tool.mass, abs=1e-6)  # measured: 5e-10 kg
    m, d = cell.model, cell.data
    parts = [m.body(name) for name in ("gripper", "bolt")]
    com_base = sum(b.mass[0] * d.xipos[b.id] for b in parts) / sum(b.mass[0] for b in parts)
    com = cell.T_base_sensor().inverse().transform(com_base)
    np.testing.assert_allclose(tool.centre_of_mass, com, atol=1e-6)  # [m]; measured: 5e-8
    np.testing.assert_allclose(tool.bias, 0.0, atol=1e-6)  # the ideal sensor has none
    assert tool.rms_force < 1e-6
    assert len(tool.T_base_tool) == 4
    np.testing.assert_allclose(bias.bias, tool.bias)
    position, angle = start.distance(end)
    assert position < 1e-4
    assert angle < 1e-3  # back where it started
    turns = [quat_angle(p.quaternion, start.quaternion) for p in tool.T_base_tool]
    np.testing.assert_allclose(turns, [0.0, 0.4, 0.4, 0.4], atol=5e-3)


def test_a_calibration_pose_outside_the_workspace_moves_nothing():
    cell = SimCell.from_seed(0)
    devices = twin_devices(cell, 0, camera=False)
    limits = SafetyLimits(workspace=((0.6, -0.5, 0.0), (0.9, 0.5, 0.8)))
    with devices:
        start = devices.robot.state().tool
        with pytest.raises(InvalidInputError, match="outside the workspace"):
            calibrate_tool(devices, ("twin", "twin"), None, limits, 3)
        assert devices.robot.state().tool.distance(start)[0] < 1e-6


def test_hrca_calibrate_tool_in_the_twin_writes_and_shows_it(tmp_path):
    out = tmp_path / "twin.calibration.json"
    runner = CliRunner()
    missing = runner.invoke(app, ["calibrate", "tool", "--backend", "sim"])
    assert missing.exit_code == 1
    assert "give the file to write with --out" in missing.output
    result = runner.invoke(
        app, ["calibrate", "tool", "--backend", "sim", "--out", str(out), "--poses", "3"]
    )
    assert result.exit_code == 0, result.output
    calibration = CellCalibration.load(out)
    assert calibration.tool.mass == pytest.approx(0.93, abs=0.03)  # sensor noise and drift
    assert calibration.tool.tool_id_source == "twin"
    assert calibration.tool.cell_file is None
    assert calibration.bias is not None
    assert calibration.camera is None
    shown = runner.invoke(app, ["calibration", "show", "--file", str(out)], env={"COLUMNS": "200"})
    assert shown.exit_code == 0, shown.output
    assert f"{calibration.tool.mass:.3f} kg" in shown.output
    assert "3 poses" in shown.output
    assert " s │" in shown.output  # its age


def test_hrca_calibrate_camera_records_the_cell_files_extrinsics(tmp_path):
    cell = write_cell(tmp_path)
    result = CliRunner().invoke(app, ["calibrate", "camera", "--config", str(cell)])
    assert result.exit_code == 0, result.output
    camera = CellCalibration.for_cell(cell).camera
    assert camera.method == "cell file"
    assert camera.views == ()
    np.testing.assert_allclose(camera.T_base_camera.position, [0.55, 0.0, 0.85])
    assert camera.cell_file.sha256 == CellFileStamp.of(cell).sha256


FLIP = quat_exp([np.pi / 2, 0.0, 0.0])  # the printed board's frame on the twin's plate


def test_hrca_calibrate_camera_solves_charuco_images(tmp_path):
    board = CharucoBoard()
    cell = SimCell.from_seed(0)
    width, height = board.size
    T_base_plate = Pose([0.47, -0.02, 0.14], quat_exp([0.25, 0.0, 0.1]))
    model = cell_model(cell.scene, cell.tool, BoardPlate(T_base_plate, (width, height), (900, 600)))
    paint_board(model, board.image(100))
    data = mujoco.MjData(model)
    data.qpos[:] = cell.data.qpos
    mujoco.mj_forward(model, data)
    twin = SimpleNamespace(model=model, data=data)
    with SimRGBDCamera(twin, np.random.default_rng(0), None, segmentation=False) as camera:
        frame = camera.capture()
    T_base_board = T_base_plate @ Pose([-width / 2, height / 2, 0.0], FLIP)
    images = tmp_path / "views"
    images.mkdir()
    cv2.imwrite(str(images / "view_0.png"), cv2.cvtColor(frame.color, cv2.COLOR_RGB2BGR))
    k = frame.intrinsics
    views = {
        "intrinsics": {
            "width": k.width,
            "height": k.height,
            "fx": k.fx,
            "fy": k.fy,
            "cx": k.cx,
            "cy": k.cy,
            "distortion": list(k.distortion),
        },
        "T_base_board": T_base_board.to_dict(),
        "views": [{"image": "view_0.png"}],
    }
    (images / "views.json").write_text(json.dumps(views))
    path = write_cell(tmp_path)
    args = ["calibrate", "camera", "--config", str(path), "--images", str(images)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    camera = CellCalibration.for_cell(path).camera
    assert camera.method == "charuco"
    assert camera.views[0]["image"] == "view_0.png"
    position, angle = camera.T_base_camera.distance(frame.T_base_camera)
    assert position < 1.5e-3
    assert np.degrees(angle) < 0.2  # as the vision tests' bounds
    assert camera.residual["rms_reprojection_px"] < 0.3
    views["views"] = [{"image": "missing.png"}]
    (images / "views.json").write_text(json.dumps(views))
    missing = CliRunner().invoke(app, args)
    assert missing.exit_code == 1
    assert "cannot read the image" in missing.output


def test_the_check_of_the_file_alone(tmp_path):
    cell, calibration = full_calibration(tmp_path)
    config = load_cell_config(cell)
    none = check_calibration(config)
    assert none.ok
    assert none.warning
    assert "no calibration file" in none.message
    calibration.save(calibration_path(cell))
    fits = check_calibration(config)  # nothing measured: no robot in reach
    assert fits.ok
    assert not fits.warning, fits.message
    assert f"tool {calibration.tool.measured}" in fits.message
    calibration.with_(camera=None).save(calibration_path(cell))
    assert "no camera calibration recorded" in check_calibration(config).message
    calibration_path(cell).write_text(
        '{"format": "hrca.cell.calibration", "version": 1, "tool": 3}'
    )
    with pytest.raises(FileFormatError, match="tool must be a JSON object, got 3"):
        check_calibration(config)
