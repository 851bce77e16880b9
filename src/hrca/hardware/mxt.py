"""The packet of MELFA real-time external control ("Mxt"): one 196-byte little-endian UDP
datagram each control cycle, the same layout in both directions.

Layout (offsets in bytes)::

      0  u16 command        0 NULL, 1 MOVE, 255 END
      2  u16 send_type      what `data` holds in a command (a `DataType`)
      4  u16 recv_type      what the controller shall put into `data` in its reply
      6  u16 reserve
      8  40-byte data       POSE: 8 × f32 x, y, z [mm], a, b, c [rad], l1, l2, then u32 sflg1,
                            u32 sflg2; JOINT: 8 × f32 [rad]; PULSE: 8 × i32
     48  u16 send_io_type, recv_io_type, bit_top, bit_mask, io_data, t_count
                            (I/O types: 0 NULL, 1 OUT general outputs, 2 IN general inputs;
                            a command writes the `bit_mask` bits of `io_data` to the 16
                            signals from `bit_top` when send_io_type is OUT, and asks for the
                            16 signals of recv_io_type from `bit_top`, which the reply holds in
                            io_data with their type in send_io_type)
     60  u32 c_count
     64  3 × (u16 recv_type_n, u16 reserve, 40-byte data)     (ends at 196)

The codec is plain: it packs and unpacks every field and checks what a packet must satisfy
(length, a known command and type codes, finite numbers); it converts no units.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass, field

from hrca.errors import DeviceError

#: Size of every Mxt packet [bytes].
PACKET_SIZE = 196
#: UDP port of the controller's real-time external control.
MXT_PORT = 10000

_HEAD = struct.Struct("<4H")
_POSE = struct.Struct("<8f2I")
_JOINT = struct.Struct("<8f8x")
_PULSE = struct.Struct("<8i8x")
_TAIL = struct.Struct("<6HI")
_BLOCK_HEAD = struct.Struct("<2H")
_DATA_SIZE = 40
_DATA_AT, _TAIL_AT, _BLOCKS_AT = 8, 48, 64
_BLOCK_SIZE = _BLOCK_HEAD.size + _DATA_SIZE


class Command(enum.IntEnum):
    """What a command packet asks of the controller."""

    NULL = 0
    MOVE = 1
    END = 255


class DataType(enum.IntEnum):
    """What a 40-byte data field holds."""

    NULL = 0
    POSE = 1
    JOINT = 2
    PULSE = 3
    POSE_FILTERED = 4
    JOINT_FILTERED = 5
    PULSE_FILTERED = 6
    FB_POSE = 7
    FB_JOINT = 8
    FB_PULSE = 9
    CMD_CURRENT = 10
    FB_CURRENT = 11


class IoType(enum.IntEnum):
    """Which signals the I/O fields address (MXT_IO_NULL, MXT_IO_OUT, MXT_IO_IN)."""

    NULL = 0
    OUT = 1
    IN = 2


_POSE_TYPES = {DataType.POSE, DataType.POSE_FILTERED, DataType.FB_POSE}
_JOINT_TYPES = {DataType.JOINT, DataType.JOINT_FILTERED, DataType.FB_JOINT}


@dataclass(frozen=True)
class MxtPose:
    """A pose as the controller speaks it (robot base frame).

    Parameters
    ----------
    x, y, z : float
        Position [mm].
    a, b, c : float
        Orientation [rad]: R = Rz(c)·Ry(b)·Rx(a).
    l1, l2 : float
        The additional axes.
    sflg1, sflg2 : int
        The posture flags.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    a: float = 0.0
    b: float = 0.0
    c: float = 0.0
    l1: float = 0.0
    l2: float = 0.0
    sflg1: int = 0
    sflg2: int = 0


#: What a data field holds: a pose, 8 joint angles [rad] or 8 motor pulses, or nothing.
Data = MxtPose | tuple[float, ...] | tuple[int, ...] | None


@dataclass(frozen=True)
class MxtBlock:
    """One of the three extra reply blocks.

    Parameters
    ----------
    recv_type : DataType
        What its data holds.
    data : MxtPose, tuple or None
        The data (see `Data`).
    """

    recv_type: DataType = DataType.NULL
    data: Data = None


@dataclass(frozen=True)
class MxtPacket:
    """One Mxt packet (command or reply); field names follow the layout above.

    Parameters
    ----------
    command : Command
        What a command asks of the controller.
    send_type : DataType
        What `data` holds in a command.
    recv_type : DataType
        What the controller shall put into `data` in its reply.
    data : MxtPose, tuple or None
        The 40-byte data field (see `Data`).
    send_io_type, recv_io_type : int
        I/O types (`IoType` codes) of the signals written and asked for.
    bit_top, bit_mask, io_data : int
        First signal number, mask of the bits written, and the 16 signals' bits.
    t_count : int
        The controller's timeout counter (u16).
    c_count : int
        The packet counter (u32; the controller is taken to echo a command's in its reply).
    blocks : tuple of MxtBlock, (3,)
        The three extra reply blocks.
    """

    command: Command = Command.NULL
    send_type: DataType = DataType.NULL
    recv_type: DataType = DataType.NULL
    data: Data = None
    send_io_type: int = 0
    recv_io_type: int = 0
    bit_top: int = 0
    bit_mask: int = 0
    io_data: int = 0
    t_count: int = 0
    c_count: int = 0
    blocks: tuple[MxtBlock, MxtBlock, MxtBlock] = field(
        default_factory=lambda: (MxtBlock(), MxtBlock(), MxtBlock())
    )


def _pack_data(kind: DataType, data: Data, where: str) -> bytes:
    if kind is DataType.NULL or data is None:
        return bytes(_DATA_SIZE)
    if kind in _POSE_TYPES:
        if not isinstance(data, MxtPose):
            raise DeviceError(f"{where}: type {kind.name} needs an MxtPose, got {data!r}")
        d = data
        return _POSE.pack(d.x, d.y, d.z, d.a, d.b, d.c, d.l1, d.l2, d.sflg1, d.sflg2)
    if kind in _JOINT_TYPES:
        if not isinstance(data, tuple) or len(data) != 8:
            raise DeviceError(f"{where}: type {kind.name} needs 8 joint values, got {data!r}")
        return _JOINT.pack(*data)
    if not isinstance(data, tuple) or len(data) != 8:
        raise DeviceError(f"{where}: type {kind.name} needs 8 integers, got {data!r}")
    return _PULSE.pack(*data)


def _unpack_data(kind: DataType, raw: bytes, where: str) -> Data:
    if kind in _POSE_TYPES:
        values = _POSE.unpack(raw)
        pose = MxtPose(*values)
        floats = values[:8]
    elif kind in _JOINT_TYPES:
        floats = _JOINT.unpack(raw)
        pose = None
    elif kind is DataType.NULL:
        return None
    else:
        return _PULSE.unpack(raw)
    if not all(math.isfinite(v) for v in floats):
        raise DeviceError(f"malformed Mxt packet: {where} ({kind.name}) holds NaN or Inf")
    return pose if pose is not None else floats


def encode(packet: MxtPacket, reply: bool = False) -> bytes:
    """The 196 bytes of `packet`.

    A command's `data` is of its `send_type`, a reply's (`reply`: the controller's) of its
    `recv_type`.

    Raises
    ------
    DeviceError
        If a data field does not match its type code (a data field left None is sent as
        zeros, except the target of a MOVE command), or a counter is out of range.
    """
    if packet.command is Command.MOVE and not reply and packet.data is None:
        raise DeviceError("a MOVE command needs its target in data")
    try:
        parts = [
            _HEAD.pack(packet.command, packet.send_type, packet.recv_type, 0),
            _pack_data(packet.recv_type if reply else packet.send_type, packet.data, "data"),
            _TAIL.pack(
                packet.send_io_type,
                packet.recv_io_type,
                packet.bit_top,
                packet.bit_mask,
                packet.io_data,
                packet.t_count,
                packet.c_count,
            ),
        ]
        for i, block in enumerate(packet.blocks):
            parts.append(_BLOCK_HEAD.pack(block.recv_type, 0))
            parts.append(_pack_data(block.recv_type, block.data, f"block {i + 1}"))
    except struct.error as error:
        raise DeviceError(f"cannot encode Mxt packet: {error}") from error
    return b"".join(parts)


def _code(kind: type[enum.IntEnum], value: int, name: str) -> enum.IntEnum:
    try:
        return kind(value)
    except ValueError:
        valid = ", ".join(f"{member.value} {member.name}" for member in kind)
        raise DeviceError(f"malformed Mxt packet: {name} = {value} is not one of {valid}") from None


def decode(raw: bytes, reply: bool = False) -> MxtPacket:
    """Parse one packet of 196 bytes.

    A command (`data` read as its `send_type`) or, with `reply`, the controller's answer
    (`data` read as its `recv_type`).

    Raises
    ------
    DeviceError
        If it is not 196 bytes, has an unknown command or type code, or holds NaN or Inf.
    """
    if len(raw) != PACKET_SIZE:
        raise DeviceError(f"malformed Mxt packet: {PACKET_SIZE} bytes expected, got {len(raw)}")
    command, send_type, recv_type, _ = _HEAD.unpack_from(raw, 0)
    command = _code(Command, command, "command")
    send_type = _code(DataType, send_type, "send_type")
    recv_type = _code(DataType, recv_type, "recv_type")
    data = _unpack_data(recv_type if reply else send_type, raw[_DATA_AT:_TAIL_AT], "data")
    tail = _TAIL.unpack_from(raw, _TAIL_AT)
    blocks = []
    for i in range(3):
        at = _BLOCKS_AT + i * _BLOCK_SIZE
        kind, _ = _BLOCK_HEAD.unpack_from(raw, at)
        kind = _code(DataType, kind, f"recv_type{i + 1}")
        at += _BLOCK_HEAD.size
        blocks.append(
            MxtBlock(kind, _unpack_data(kind, raw[at : at + _DATA_SIZE], f"block {i + 1}"))
        )
    return MxtPacket(command, send_type, recv_type, data, *tail, blocks=tuple(blocks))
