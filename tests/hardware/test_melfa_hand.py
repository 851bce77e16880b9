"""MelfaGripper against the fake controller: the hand's bits in the Mxt I/O fields, the wait
for the check inputs, and the timeout."""

import math
import struct

import pytest
from hardware_fakes import melfa_robot

from hrca.errors import DeviceError, InvalidInputError
from hrca.hardware.melfa_hand import HandSignals, MelfaGripper
from hrca.hardware.mxt import IoType
from hrca.hardware.mxt_link import IoReading, IoRequest

#: Offset of the I/O fields in an Mxt packet: send_io_type, recv_io_type, bit_top, bit_mask,
#: io_data (5 × u16, little-endian).
IO_AT = 48
SIGNALS = HandSignals(open_output=900, close_output=901, timeout=0.5)


def io_bytes(record: dict) -> tuple[int, ...]:
    return struct.unpack_from("<5H", record["raw"], IO_AT)


def commands_since(fake, start: int) -> list[dict]:
    return [r for r in fake.received[start:] if r["command"] != 255]


def test_grip_writes_the_close_bit_then_waits_for_the_check_inputs(fake_melfa, robot):
    fake_melfa.io_delay = 0.05
    with MelfaGripper(robot, SIGNALS) as gripper:
        assert not gripper.holding  # both check inputs off: not closed
        start = len(fake_melfa.received)
        gripper.grip()
        assert gripper.holding
        grip = commands_since(fake_melfa, start)
        start = len(fake_melfa.received)
        gripper.release()
        assert not gripper.holding
        release = commands_since(fake_melfa, start)
    # The hold, then OUT at 900: mask 0b11 (900, 901), data 0b10 (901 on, 900 off), and the
    # outputs asked back; then reads of the inputs from 900 until 901 is on and 900 off.
    assert io_bytes(grip[0]) == (0, 0, 0, 0, 0)
    assert io_bytes(grip[1]) == (1, 1, 900, 0b11, 0b10)
    assert all(io_bytes(r) == (0, 2, 900, 0, 0) for r in grip[2:])
    assert len(grip) >= 3
    assert io_bytes(release[1]) == (1, 1, 900, 0b11, 0b01)
    assert fake_melfa.outputs == {900: True, 901: False}
    assert all(r["command"] == 1 for r in grip + release)  # the link kept alive
    poses = {r["pose"][:6] for r in grip + release}
    assert len(poses) == 1  # holding still
    assert fake_melfa.errors == []


def test_the_reply_io_is_exposed(fake_melfa, robot):
    robot.request_io(IoRequest(900, IoType.OUT, 0b1, 0b1, IoType.OUT))
    robot.hold()
    reading = robot.io
    assert reading == IoReading(IoType.OUT, 900, 0b1)
    assert reading.bit(900) is True
    assert reading.bit(901) is False
    assert reading.bit(930) is None
    robot.hold()
    assert robot.io.kind is IoType.NULL  # one request, one packet
    assert robot.io.bit(900) is None


def test_a_hand_that_never_reports_times_out(fake_melfa, robot):
    fake_melfa.io_delay = math.inf  # the check inputs never follow
    with MelfaGripper(robot, SIGNALS) as gripper:
        with pytest.raises(DeviceError, match=r"did not report closed within 0\.5 s"):
            gripper.grip()
        assert not gripper.holding
        assert fake_melfa.outputs[901] is True  # the command itself went out


def test_connect_reads_a_closed_hand_and_close_keeps_it_closed(fake_melfa, robot):
    fake_melfa.io_delay = 0.0
    robot.request_io(IoRequest(900, IoType.OUT, 0b11, 0b10))
    robot.hold()
    gripper = MelfaGripper(robot, SIGNALS)
    gripper.connect()
    assert gripper.holding
    gripper.close()
    assert fake_melfa.outputs[901] is True


def test_before_connect_nothing_is_sent(fake_melfa):
    robot = melfa_robot(fake_melfa)
    gripper = MelfaGripper(robot, SIGNALS)
    with pytest.raises(DeviceError, match="not connected"):
        gripper.grip()
    with pytest.raises(DeviceError, match="not connected"):
        gripper.release()
    with pytest.raises(DeviceError, match="not connected"):
        gripper.connect()  # the robot's link is not open
    assert fake_melfa.received == []


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"close_output": 900}, "must differ"),
        ({"close_output": 920}, "within 16"),
        ({"opened_input": None, "closed_input": None}, "needs an opened or a closed"),
        ({"opened_input": 900, "closed_input": 1000}, "within 16"),
        ({"open_output": -1}, "signal number"),
        ({"timeout": 0.0}, "timeout"),
    ],
)
def test_bad_signals_are_refused(options, message):
    with pytest.raises(InvalidInputError, match=message):
        HandSignals(**options)
