"""MxtLink on its own against the fake controller: the NULL handshake, counters and END, the
reply bookkeeping (lost, late, duplicated, reordered, malformed, never sent), the stop after
`max_lost`, the send-interval and controller-timeout figures, and the I/O fields."""

import math
import socket
import struct
import threading
import time

import numpy as np
import pytest
from hardware_fakes import FakeMelfa, wait_for

from hrca.devices import Clock
from hrca.errors import DeviceError, InvalidInputError
from hrca.hardware.mxt import Command, DataType, IoType, MxtBlock, MxtPacket, MxtPose, encode
from hrca.hardware.mxt_link import IoReading, IoRequest, MxtLink

PERIOD = 0.0035
#: The fake's feedback: (400, 0, 400) mm, A = π, posture flags (7, 0); toy joints (8,).
HOME = MxtPose(400.0, 0.0, 400.0, math.pi, 0.0, 0.0, 0.0, 0.0, 7, 0)


class TickClock(Clock):
    """Counts its readings: 1.0, 2.0, … [s]."""

    def __init__(self) -> None:
        self.readings = 0

    def now(self) -> float:
        self.readings += 1
        return float(self.readings)

    def sleep(self, duration: float) -> None:
        pass


def mxt_link(fake, **options) -> MxtLink:
    """A link to the fake; it waits 50 ms for a reply unless told otherwise (a starved test
    machine must not turn slow replies into lost ones)."""
    options.setdefault("reply_timeout", 0.05)
    return MxtLink("127.0.0.1", PERIOD, port=fake.port, **options)


def move(link: MxtLink, dx_mm: float):
    """One MOVE to the fake's home pose shifted by `dx_mm` along x."""
    target = MxtPose(400.0 + dx_mm, 0.0, 400.0, math.pi, 0.0, 0.0, 0.0, 0.0, 7, 0)
    return link.cycle(Command.MOVE, DataType.POSE, target)


@pytest.fixture
def link(fake_melfa):
    with mxt_link(fake_melfa, max_lost=3) as link:
        yield link


def test_connect_sends_null_until_answered_and_keeps_the_feedback_as_sent():
    clock = TickClock()
    with FakeMelfa() as fake, mxt_link(fake, clock=clock) as link:
        feedback = link.feedback
        assert fake.received[0]["command"] == 0
        assert fake.received[0]["recv_type"] == DataType.FB_POSE
        assert fake.received[0]["blocks"] == [DataType.FB_JOINT, 0, 0]
        assert feedback.pose.sflg1 == 7
        np.testing.assert_allclose(
            [feedback.pose.x, feedback.pose.z, feedback.pose.a], [400.0, 400.0, math.pi], atol=1e-4
        )
        np.testing.assert_allclose(feedback.joints, [0.4, 0.0, 0.4, math.pi, 0, 0, 0, 0], atol=1e-6)
        assert feedback.time == clock.readings  # stamped when it was read
        assert (feedback.gap, feedback.previous_joints) == (0, None)
        assert feedback.counter == fake.received[-1]["c_count"]


def test_cycles_count_up_end_closes_and_the_feedback_chains(fake_melfa):
    with mxt_link(fake_melfa) as link:
        first = link.feedback
        returned = [move(link, 0.5 * k) for k in range(1, 11)]
        assert returned[-1] is link.feedback
        np.testing.assert_allclose(link.feedback.pose.x, 405.0, atol=1e-4)
        assert link.feedback.gap == 1
        np.testing.assert_array_equal(link.feedback.previous_joints, returned[-2].joints)
        assert returned[0].previous_joints is first.joints
        figures = link.statistics()
    assert not link.connected
    assert link.feedback is returned[-1]  # kept after close
    assert wait_for(lambda: fake_melfa.received[-1]["command"] == Command.END)
    counters = [r["c_count"] for r in fake_melfa.received]
    assert counters == list(range(1, len(counters) + 1))
    assert figures.cycles == figures.answered == len(counters) - 1  # END not counted
    assert (figures.lost, figures.late, figures.malformed) == (0, 0, 0)
    assert fake_melfa.errors == []


def test_a_lost_reply_is_counted_and_the_link_goes_on(fake_melfa, link):
    fake_melfa.inject("drop")
    before = link.feedback
    assert move(link, 0.2) is before  # nothing came: the old feedback
    feedback = move(link, 0.4)
    figures = link.statistics()
    assert (figures.lost, figures.answered) == (1, figures.cycles - 1)
    assert feedback.gap == 2  # two counter steps from the reply before it
    assert link.fault is None


def test_lost_in_a_row_stop_the_link_and_nothing_more_is_sent_but_end(fake_melfa, link):
    fake_melfa.inject("drop", 3)
    move(link, 0.2)
    move(link, 0.4)
    with pytest.raises(DeviceError, match="has stopped: 3 replies in a row lost"):
        move(link, 0.6)
    assert link.fault == "3 replies in a row lost"
    sent = len(fake_melfa.received)
    with pytest.raises(DeviceError, match="has stopped"):
        move(link, 0.8)
    assert len(fake_melfa.received) == sent
    link.close()
    assert wait_for(lambda: len(fake_melfa.received) == sent + 1)
    assert fake_melfa.received[-1]["command"] == Command.END
    assert link.statistics().lost == 3


def test_lost_not_in_a_row_do_not_stop_the_link(fake_melfa, link):
    for _ in range(3):
        fake_melfa.inject("drop", 2)
        move(link, 0.2)
        move(link, 0.2)
        move(link, 0.2)
    assert link.statistics().lost == 6
    assert link.fault is None


def test_late_reply_is_counted_and_its_feedback_used(fake_melfa, link):
    fake_melfa.inject("late")
    move(link, 0.2)  # its reply comes only just before the next one
    late_counter = fake_melfa.received[-1]["c_count"]
    feedback = move(link, 0.4)
    figures = link.statistics()
    assert (figures.lost, figures.late, figures.reordered) == (1, 1, 0)
    assert feedback.counter == late_counter + 1
    assert feedback.gap == 1  # the late reply was the one before it


def test_duplicated_reply_is_ignored(fake_melfa, link):
    fake_melfa.inject("duplicate")
    for k in range(1, 4):
        feedback = move(link, 0.2 * k)
    figures = link.statistics()
    assert (figures.duplicated, figures.lost, figures.late) == (1, 0, 0)
    np.testing.assert_allclose(feedback.pose.x, 400.6, atol=1e-4)


def test_reordered_reply_is_ignored(fake_melfa, link):
    fake_melfa.inject("reorder")
    move(link, 0.2)  # its reply comes after the next one
    move(link, 0.4)
    feedback = move(link, 0.6)
    figures = link.statistics()
    assert (figures.lost, figures.reordered, figures.late) == (1, 1, 0)
    np.testing.assert_allclose(feedback.pose.x, 400.6, atol=1e-4)


@pytest.mark.parametrize(
    ("kind", "message"),
    [("short", "196 bytes expected, got 100"), ("nan", "NaN"), ("bad_command", "command = 7")],
)
def test_malformed_reply_is_rejected_with_its_error(fake_melfa, link, kind, message):
    fake_melfa.inject(kind)
    before = link.feedback
    assert move(link, 0.2) is before
    feedback = move(link, 0.4)
    figures = link.statistics()
    assert (figures.malformed, figures.lost) == (1, 1)
    assert message in link.last_error
    np.testing.assert_allclose(feedback.pose.x, 400.4, atol=1e-4)


def test_malformed_replies_in_a_row_stop_with_the_reason(fake_melfa, link):
    fake_melfa.inject("short", 3)
    move(link, 0.2)
    move(link, 0.4)
    with pytest.raises(DeviceError, match=r"lost \(last error: .*196 bytes expected"):
        move(link, 0.6)


class AheadPeer:
    """A controller that answers each command with its counter plus `ahead[i]` (i: the
    command's index), built with hrca's codec (the bookkeeping is under test, not the layout)."""

    def __init__(self, ahead: list[int]) -> None:
        self.ahead = ahead
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(2.0)
        self.port = self.sock.getsockname()[1]
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        for extra in self.ahead:
            raw, address = self.sock.recvfrom(1024)
            (c_count,) = struct.unpack_from("<I", raw, 60)
            reply = MxtPacket(
                Command.NULL,
                recv_type=DataType.FB_POSE,
                data=HOME,
                c_count=c_count + extra,
                blocks=(MxtBlock(DataType.FB_JOINT, (0.0,) * 8), MxtBlock(), MxtBlock()),
            )
            self.sock.sendto(encode(reply, reply=True), address)


def test_a_reply_to_a_command_never_sent_is_malformed():
    peer = AheadPeer([0, 5])
    link = MxtLink("127.0.0.1", PERIOD, port=peer.port, reply_timeout=0.2)
    with link:
        first = link.feedback
        assert link.cycle(Command.NULL, DataType.NULL, None) is first
        figures = link.statistics()
        assert (figures.malformed, figures.lost) == (1, 1)
        assert link.last_error == f"reply to command {first.counter + 6}, which was never sent"
    peer.thread.join(2.0)
    peer.sock.close()


def test_send_intervals_missed_cycles_and_controller_timeouts(fake_melfa, link):
    fresh = MxtLink("127.0.0.1", PERIOD, port=fake_melfa.port).statistics()
    assert (fresh.cycles, fresh.missed_cycles) == (0, 0)
    assert math.isnan(fresh.cycle_p50)
    assert math.isnan(fresh.cycle_max)
    move(link, 0.1)
    time.sleep(10 * PERIOD)  # the controller sees ticks without a command
    move(link, 0.2)
    figures = link.statistics()
    assert figures.missed_cycles >= 9  # an interval of ≥ 10 periods skips ≥ 9
    assert figures.cycle_max >= 10 * PERIOD
    assert figures.cycle_p50 <= figures.cycle_p99 <= figures.cycle_max
    assert figures.controller_timeouts >= 1


def test_the_io_request_goes_out_with_one_packet_and_its_reading_comes_back(fake_melfa, link):
    link.request_io(IoRequest(900, IoType.OUT, 0b11, 0b10, IoType.OUT))
    link.request_io(IoRequest(900, IoType.OUT, 0b11, 0b01, IoType.OUT))  # replaces the first
    written = move(link, 0.0)
    assert struct.unpack_from("<5H", fake_melfa.received[-1]["raw"], 48) == (1, 1, 900, 3, 1)
    assert written.io == IoReading(IoType.OUT, 900, 0b01)
    assert fake_melfa.outputs == {900: True, 901: False}
    assert move(link, 0.0).io == IoReading(IoType.NULL, 0, 0)  # one request, one packet
    assert struct.unpack_from("<5H", fake_melfa.received[-1]["raw"], 48) == (0, 0, 0, 0, 0)
    fake_melfa.io_delay = 0.0
    link.request_io(IoRequest(896, read=IoType.IN))
    reading = move(link, 0.0).io
    assert (reading.kind, reading.bit(900), reading.bit(901)) == (IoType.IN, True, False)
    assert fake_melfa.errors == []


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"bit_top": -1}, "bit_top must be an integer"),
        ({"bit_top": 0, "mask": 1 << 16}, "mask must be an integer"),
        ({"bit_top": 0, "data": True}, "data must be an integer"),
        ({"bit_top": 0, "write": IoType.IN}, "only outputs can be written"),
    ],
)
def test_bad_io_requests_are_refused(fields, message):
    with pytest.raises(InvalidInputError, match=message):
        IoRequest(**fields)


def test_before_connect_nothing_is_sent_and_without_a_controller_connect_fails(fake_melfa):
    link = mxt_link(fake_melfa)
    with pytest.raises(InvalidInputError, match="needs an IoRequest"):
        link.request_io((900, 1))
    with pytest.raises(DeviceError, match="is not open"):
        move(link, 0.0)
    assert fake_melfa.received == []
    fake_melfa.silence()
    silent = mxt_link(fake_melfa, connect_timeout=0.1)
    with pytest.raises(DeviceError, match="no reply from the MELFA controller"):
        silent.connect()
    assert not silent.connected
    assert silent.feedback is None
    assert all(r["command"] == Command.NULL for r in fake_melfa.received)
    assert silent.statistics().lost == 0  # connect's NULLs are not lost cycles


def test_bad_arguments():
    with pytest.raises(InvalidInputError, match="max_lost"):
        MxtLink("127.0.0.1", PERIOD, max_lost=0)
    with pytest.raises(InvalidInputError, match="reply_timeout"):
        MxtLink("127.0.0.1", PERIOD, reply_timeout=0.0)
    with pytest.raises(InvalidInputError, match="period"):
        MxtLink("127.0.0.1", 0.0)
