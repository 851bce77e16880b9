"""Writing files safely: what writing a path would destroy is refused."""

import pytest

from hrca.errors import InvalidInputError
from hrca.files import refuse_same_file


def test_refuse_same_file_sees_through_other_names(tmp_path):
    source = tmp_path / "demo.h5"
    source.write_bytes(b"demonstration")
    (tmp_path / "alias.h5").hardlink_to(source)
    for name in ("demo.h5", "./demo.h5", "alias.h5"):
        with pytest.raises(InvalidInputError, match=r"is the demonstration .*demo\.h5 itself"):
            refuse_same_file(tmp_path / name, source, "the demonstration")
    refuse_same_file(tmp_path / "skill.json", source, "the demonstration")  # no such file yet
    assert source.read_bytes() == b"demonstration"
