"""Fuzz the skill reader (`hrca.assembly.skill.Skill.load`, JSON) with arbitrary files.

Documented error: FileFormatError (FileNotFoundError cannot happen: the file exists).
"""

import contextlib
import sys

import atheris
from _harness import fuzz, scratch_file

with atheris.instrument_imports(include=["hrca"]):
    from hrca.assembly.skill import Skill
    from hrca.errors import FileFormatError

PATH = scratch_file(".json")


def one_input(data: bytes) -> None:
    PATH.write_bytes(data)
    with contextlib.suppress(FileFormatError):
        Skill.load(PATH)


if __name__ == "__main__":
    fuzz("skill", one_input)
    sys.exit(0)
