"""The run folder: run.json written atomically, where it can be, with errors naming it."""

import json

import pytest

from hrca.assembly.run_folder import write_run
from hrca.assembly.task import TaskOutcome
from hrca.errors import FileWriteError, InvalidInputError


def test_a_run_folder_is_written_and_bad_places_are_named(tmp_path):
    write_run(tmp_path / "a" / "run", TaskOutcome(message="never started"), {"scene_seed": 3})
    document = json.loads((tmp_path / "a" / "run" / "run.json").read_text())
    assert (document["format"], document["message"]) == ("hrca.assembly.run", "never started")
    assert document["scene_seed"] == 3
    assert (document["search"], document["T_base_hole_seen"]) == (None, None)
    (tmp_path / "file").write_text("keep")
    with pytest.raises(FileWriteError) as error:
        write_run(tmp_path / "file" / "run", TaskOutcome())
    assert str(error.value) == (
        f"cannot write {tmp_path / 'file' / 'run' / 'run.json'}: {tmp_path / 'file'} is a file, "
        "not a directory"
    )
    (tmp_path / "b" / "run.json").mkdir(parents=True)
    with pytest.raises(InvalidInputError, match=r"b/run\.json is a directory, not a file"):
        write_run(tmp_path / "b", TaskOutcome())
    assert (tmp_path / "file").read_text() == "keep"
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["run.json"]
