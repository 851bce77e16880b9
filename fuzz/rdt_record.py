"""Fuzz the ATI RDT record decoder (`hrca.hardware.netft.decode_record`).

Documented error: DeviceError. A record that decodes must encode back to the same 36 bytes.
"""

import sys

import atheris
from _harness import fuzz

with atheris.instrument_imports(include=["hrca"]):
    from hrca.errors import DeviceError
    from hrca.hardware.netft import decode_record, encode_record


def one_input(data: bytes) -> None:
    try:
        record = decode_record(data)
    except DeviceError:
        return
    if encode_record(record) != data:
        raise AssertionError(f"RDT round trip changed the record {record}")


if __name__ == "__main__":
    fuzz("rdt_record", one_input)
    sys.exit(0)
