"""Fuzz the Mxt packet decoder (`hrca.hardware.mxt.decode`) with arbitrary datagrams.

The first byte picks a command (even) or a reply (odd), the rest is the datagram. Documented
error: DeviceError. A packet that decodes and encodes again must decode to itself.
"""

import sys

import atheris
from _harness import fuzz

with atheris.instrument_imports(include=["hrca"]):
    from hrca.errors import DeviceError
    from hrca.hardware.mxt import decode, encode


def one_input(data: bytes) -> None:
    if not data:
        return
    reply, raw = bool(data[0] & 1), data[1:]
    try:
        packet = decode(raw, reply=reply)
    except DeviceError:
        return
    try:
        again = encode(packet, reply=reply)
    except DeviceError:  # a MOVE command without target data decodes, but is never sent
        return
    if decode(again, reply=reply) != packet:
        raise AssertionError(f"Mxt round trip changed the packet {packet}")


if __name__ == "__main__":
    fuzz("mxt_packet", one_input)
    sys.exit(0)
