"""Fuzz the cell-file reader (`hrca.cell.config.load_cell_config`, TOML) with arbitrary files.

Documented error: FileFormatError.
"""

import contextlib
import sys

import atheris
from _harness import fuzz, scratch_file

with atheris.instrument_imports(include=["hrca"]):
    from hrca.cell.config import load_cell_config
    from hrca.errors import FileFormatError

PATH = scratch_file(".toml")


def one_input(data: bytes) -> None:
    PATH.write_bytes(data)
    with contextlib.suppress(FileFormatError):
        load_cell_config(PATH)


if __name__ == "__main__":
    fuzz("cell_file", one_input)
    sys.exit(0)
