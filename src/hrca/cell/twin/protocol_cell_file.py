"""A cell file for the protocol twin on free loopback ports: a copy of a twin cell file
(configs/twin-cell.toml) with every port replaced by one free now, the camera's recording in a
folder of its own, and, where asked, the drivers sent to other ports than the ones served (a
relay in between)."""

from __future__ import annotations

import re
import socket
from pathlib import Path

from hrca.errors import FileFormatError

#: The tables whose `port` a copy changes, and the kind of socket each serves on.
PORTS = {"robot": socket.SOCK_DGRAM, "force_torque": socket.SOCK_DGRAM, "pedal": socket.SOCK_STREAM}


def free_port(kind: int) -> int:
    """A loopback port free now for sockets of `kind` (SOCK_DGRAM or SOCK_STREAM)."""
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def protocol_cell_file(template: Path, folder: Path) -> Path:
    """FOLDER/twin-cell.toml: `template` with free ports and the recording in `folder`.

    Raises
    ------
    FileFormatError
        If a table of `PORTS` has no ``port`` or the file names no ``recording``.
    """
    text = Path(template).read_text(encoding="utf-8")
    for table, kind in PORTS.items():
        text = with_port(text, table, free_port(kind), template)
    text, found = re.subn(
        r'^recording = "[^"]*"',
        f'recording = "{folder / "twin.db3"}"',
        text,
        count=1,
        flags=re.MULTILINE,
    )
    if not found:
        raise FileFormatError(f"{template}: no camera recording = ... to point at the twin")
    path = folder / "twin-cell.toml"
    path.write_text(text, encoding="utf-8")
    return path


def with_port(text: str, table: str, port: int, name: object = "the cell file") -> str:
    """`text` (a cell file) with the ``port`` of ``[table]`` set to `port`.

    Raises
    ------
    FileFormatError
        If ``[table]`` has no ``port`` before the next table.
    """
    pattern = rf"(^\[{table}\][^\[]*?^port = )\d+"
    changed, found = re.subn(pattern, rf"\g<1>{port}", text, count=1, flags=re.MULTILINE | re.S)
    if not found:
        raise FileFormatError(f"{name}: [{table}] has no port = ...")
    return changed
