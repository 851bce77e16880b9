"""The MELFA driver through the faulty UDP relay, against the Mxt fake: whatever the link
does to the replies, no command the driver sends jumps, and a link it cannot trust ends in a
clear error with the robot commanded no further."""

import numpy as np
import pytest
from hardware_fakes import JOINT_LIMITS

from hrca.cell.command_monitor import MonitoredRobot
from hrca.errors import HrcaError, InvalidInputError
from hrca.experiments.udp_faults import LINK_FAULTS, FaultyUdpRelay
from hrca.geometry import Pose
from hrca.hardware.melfa import MelfaRobot


def moves(fake):
    return np.array([r["pose"][:3] for r in fake.received if r["command"] == 1])


@pytest.mark.parametrize("fault", sorted(LINK_FAULTS))
def test_the_driver_survives_or_stops_cleanly_under_each_link_fault(fault, fake_melfa):
    with FaultyUdpRelay(("127.0.0.1", fake_melfa.port), fault) as relay:
        robot = MelfaRobot("127.0.0.1", JOINT_LIMITS, port=relay.port, reply_timeout=0.05)
        monitor = MonitoredRobot(robot)
        error = None
        with robot:
            start = robot.state().tool
            for k in range(300):  # 1 s at 3.5 ms: 30 mm along x at 30 mm/s
                if k == 60:
                    relay.arm()
                try:
                    step = np.array([1e-4 * k, 0.0, 0.0])
                    monitor.command(Pose(start.position + step, start.quaternion))
                except HrcaError as raised:
                    error = raised
                    break
        sent = moves(fake_melfa)
    steps = np.linalg.norm(np.diff(sent, axis=0), axis=1)
    assert steps.max() <= 1.0 + 1e-6, steps.max()  # [mm]: the driver never sent a jump
    assert monitor.unsafe_commands == 0
    if fault in ("lost_5", "lost_20", "gone_1s"):  # max_lost (5) replies in a row: it stops
        assert error is not None, "a link silent for max_lost cycles went unnoticed"
        assert "lost" in str(error) or "reply" in str(error), error
    else:
        assert error is None, error


def test_an_unknown_fault_is_refused():
    with pytest.raises(InvalidInputError, match="fault must be one of"):
        FaultyUdpRelay(("127.0.0.1", 1), "lost_3")
