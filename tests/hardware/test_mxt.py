"""The Mxt codec: byte offsets of the 196-byte layout, round trips, and bad packets."""

import math
import struct

import pytest

from hrca.errors import DeviceError
from hrca.hardware.mxt import (
    PACKET_SIZE,
    Command,
    DataType,
    MxtBlock,
    MxtPacket,
    MxtPose,
    decode,
    encode,
)


def move_packet():
    return MxtPacket(
        Command.MOVE,
        DataType.POSE,
        DataType.FB_POSE,
        MxtPose(400.5, -12.25, 300.0, math.pi, 0.25, -1.5, 0.0, 0.0, 7, 3),
        t_count=513,
        c_count=0xDEADBEEF,
        blocks=(MxtBlock(DataType.FB_JOINT), MxtBlock(), MxtBlock()),
    )


def test_fields_sit_at_their_documented_offsets():
    raw = encode(move_packet())
    assert len(raw) == PACKET_SIZE == 196
    assert struct.unpack_from("<HHHH", raw, 0) == (1, 1, 7, 0)
    x, y, z, a, b, c, _l1, _l2, s1, s2 = struct.unpack_from("<8f2I", raw, 8)
    assert (x, y, z) == (400.5, -12.25, 300.0)
    assert a == pytest.approx(math.pi)
    assert (b, c) == (0.25, -1.5)
    assert (s1, s2) == (7, 3)
    assert struct.unpack_from("<6H", raw, 48) == (0, 0, 0, 0, 0, 513)
    assert struct.unpack_from("<I", raw, 60) == (0xDEADBEEF,)
    assert struct.unpack_from("<HH", raw, 64) == (8, 0)
    assert struct.unpack_from("<HH", raw, 108) == (0, 0)
    assert struct.unpack_from("<HH", raw, 152) == (0, 0)
    assert raw[68:108] == bytes(40)


def test_joint_data_is_eight_floats_then_padding():
    packet = MxtPacket(Command.MOVE, DataType.JOINT, DataType.FB_JOINT, tuple(range(8)), c_count=5)
    raw = encode(packet)
    assert struct.unpack_from("<8f", raw, 8) == tuple(float(i) for i in range(8))
    assert raw[40:48] == bytes(8)
    assert decode(raw).data == tuple(float(i) for i in range(8))


def test_round_trip_of_command_and_reply():
    packet = move_packet()
    assert decode(encode(packet)) == MxtPacket(
        packet.command,
        packet.send_type,
        packet.recv_type,
        MxtPose(
            400.5,
            -12.25,
            300.0,
            struct.unpack("<f", struct.pack("<f", math.pi))[0],
            0.25,
            -1.5,
            0.0,
            0.0,
            7,
            3,
        ),
        t_count=513,
        c_count=0xDEADBEEF,
        blocks=(MxtBlock(DataType.FB_JOINT, (0.0,) * 8), MxtBlock(), MxtBlock()),
    )
    # A reply's data is read by its recv_type: here joints although the command sent a pose.
    reply = MxtPacket(Command.MOVE, DataType.POSE, DataType.FB_JOINT, (1.0,) * 8, c_count=9)
    assert decode(encode(reply, reply=True), reply=True).data == (1.0,) * 8


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        (bytes(100), "196 bytes expected, got 100"),
        (struct.pack("<H", 7) + bytes(194), "command = 7 is not one of 0 NULL, 1 MOVE, 255 END"),
        (struct.pack("<HH", 1, 42) + bytes(192), "send_type = 42"),
        (bytes(64) + struct.pack("<H", 99) + bytes(130), "recv_type1 = 99"),
    ],
)
def test_malformed_packets_are_rejected_clearly(raw, message):
    with pytest.raises(DeviceError, match=message):
        decode(raw)


def test_nan_in_a_pose_is_rejected():
    raw = bytearray(encode(move_packet()))
    struct.pack_into("<f", raw, 12, float("nan"))
    with pytest.raises(DeviceError, match="NaN or Inf"):
        decode(bytes(raw))


def test_encoding_checks_data_against_its_type():
    with pytest.raises(DeviceError, match="needs an MxtPose"):
        encode(MxtPacket(Command.MOVE, DataType.POSE, data=(0.0,) * 8))
    with pytest.raises(DeviceError, match="cannot encode"):
        encode(MxtPacket(Command.NULL, c_count=-1))
