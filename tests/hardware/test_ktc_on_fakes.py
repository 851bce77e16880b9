"""The KTC (hrca.control) running unchanged on the real drivers, which talk to the fake
MELFA and the fake Net F/T over loopback: the robot goes the way the push says."""

import numpy as np
from hardware_fakes import melfa_robot

from hrca.control.admittance import AdmittanceController, KTCGains, SafetyLimits, Stop
from hrca.control.teaching import run_teaching
from hrca.geometry import Pose, quat_angle


def test_the_robot_follows_the_push(fake_melfa, fake_netft):
    fake_netft.wrench = np.array([0.3, -0.2, 9.0, 0.01, 0.0, 0.0])  # the tool's weight, a bias
    # A shared test machine can delay a sample; a real cell keeps the default 20 ms.
    limits = SafetyLimits(max_age=0.1)
    ktc = AdmittanceController(KTCGains(), limits, 0.0035, Pose())
    ktc.reset(Pose([0.4, 0.0, 0.4]))
    ktc.step(Pose([0.4, 0.0, 0.4]), np.zeros(6), 0.0, False)  # compile before the link opens
    with melfa_robot(fake_melfa) as robot, fake_netft.sensor() as sensor:
        assert robot.period == ktc.period
        assert sensor.T_tool_sensor.distance(ktc.T_tool_sensor) == (0.0, 0.0)
        sensor.tare(20)
        start = robot.state().tool
        # The tool points down (A = π), sensor frame = tool frame: a push along the sensor's
        # +y is a push along the base's −y.
        fake_netft.wrench = fake_netft.wrench + np.array([0.0, 10.0, 0.0, 0.0, 0.0, 0.0])
        states = []

        def on_cycle(state, wrench, step):
            states.append(state)
            return False

        outcome = run_teaching(robot, sensor, ktc, on_cycle, max_duration=0.4)
        end = robot.state().tool
        figures = robot.statistics()
    assert outcome.stop is Stop.NONE
    assert outcome.cycles > 50
    moved = end.position - start.position
    assert moved[1] < -0.01
    assert abs(moved[0]) < 0.1 * abs(moved[1])
    assert abs(moved[2]) < 0.1 * abs(moved[1])
    assert quat_angle(end.quaternion, start.quaternion) < 1e-3
    y = np.array([s.tool.position[1] for s in states])
    assert np.all(np.diff(y) <= 1e-6)  # steadily the way of the push
    np.testing.assert_allclose(fake_melfa.position_m(), end.position, atol=1e-5)
    assert figures.answered >= 0.9 * figures.cycles
