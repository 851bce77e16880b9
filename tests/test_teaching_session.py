"""Teaching between two pedal presses, recorded as it happens (here on the twin)."""

import numpy as np
import pytest

from hrca.control.admittance import AdmittanceController, KTCGains, SafetyLimits
from hrca.errors import HrcaError
from hrca.geometry import Pose
from hrca.recording import read_demonstration
from hrca.sim.cell import SimCell
from hrca.sim.ft_sensor import ForceTorqueModel, SimForceTorqueSensor
from hrca.sim.pedal import SimStepSignal
from hrca.sim.robot import SimRobot
from hrca.teaching_session import record_with_pedal


def test_pedal_to_pedal_records_the_push(tmp_path):
    cell = SimCell.from_seed(0)
    with (
        SimRobot(cell) as robot,
        SimForceTorqueSensor(cell, np.random.default_rng(0), ForceTorqueModel.ideal()) as ft,
        SimStepSignal(cell) as pedal,
    ):
        ktc = AdmittanceController(KTCGains(), SafetyLimits(), robot.period, ft.T_tool_sensor)
        ktc.reset(robot.state().tool)
        start = robot.state().tool.position.copy()
        pedal.press_at(cell.time + 0.2)
        pedal.press_at(cell.time + 1.2)
        cell.on_step(
            lambda: cell.push(np.array([0.0, 8.0, 0.0]) if cell.time > 0.3 else np.zeros(3))
        )
        holes = [
            Pose(start + np.array([0.0, 0.5, 0.0])),
            Pose(start + np.array([0.0, 0.03, -0.05])),
        ]
        outcome = record_with_pedal(robot, ft, pedal, ktc, tmp_path / "demo.h5", "twin", holes)
    demo = read_demonstration(tmp_path / "demo.h5")
    assert demo.complete
    assert [name for _, name in demo.events] == ["pedal", "pedal"]
    assert outcome.duration == pytest.approx(1.0, abs=0.02)
    moved = demo.positions[-1] - start
    assert moved[1] > 0.02  # pushed along +y, it went along +y
    assert abs(moved[0]) < 0.002
    assert demo.hole.distance(holes[1])[0] == 0.0  # the hole nearest the tip at the end


def test_no_press_means_no_teaching(tmp_path):
    cell = SimCell.from_seed(0)
    with SimRobot(cell) as robot, SimForceTorqueSensor(cell, np.random.default_rng(0)) as ft:
        ktc = AdmittanceController(KTCGains(), SafetyLimits(), robot.period, ft.T_tool_sensor)
        with SimStepSignal(cell) as pedal, pytest.raises(HrcaError, match="no pedal press"):
            record_with_pedal(robot, ft, pedal, ktc, tmp_path / "demo.h5", "twin", (), 0.5)
    assert not (tmp_path / "demo.h5").exists()
