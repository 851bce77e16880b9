"""Versioned JSON files: atomic writes and clear errors."""

import json
import os
import stat

import pytest

from hrca.errors import FileFormatError, FileWriteError, InvalidInputError
from hrca.jsonfile import read_json, write_json


def test_round_trip_and_header(tmp_path):
    path = tmp_path / "a" / "b.json"
    write_json(path, {"format": "x", "version": 1, "value": [1.5, 2]})
    assert read_json(path, "x", {1}) == {"format": "x", "version": 1, "value": [1.5, 2]}


def test_write_is_atomic_and_leaves_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "b.json"
    write_json(path, {"format": "x", "version": 1})

    def crash(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="disk full"):
        write_json(path, {"format": "x", "version": 2})
    assert json.loads(path.read_text())["version"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["b.json"]


def test_nan_is_refused_on_write(tmp_path):
    with pytest.raises(ValueError, match="not JSON compliant"):
        write_json(tmp_path / "c.json", {"format": "x", "version": 1, "v": float("nan")})


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[1, 2]", "must hold a JSON object"),
        ('{"format": "y", "version": 1}', "has format 'y', expected 'x'"),
        ('{"format": "x"}', "version None of x; this hrca reads \\[1\\]"),
        ("{", "not a valid JSON file"),
    ],
)
def test_bad_files_say_what_is_wrong(tmp_path, text, message):
    path = tmp_path / "d.json"
    path.write_text(text)
    with pytest.raises(FileFormatError, match=message):
        read_json(path, "x", {1})


def test_missing_file_is_a_file_not_found_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_json(tmp_path / "nope.json", "x", {1})


def test_a_target_that_is_not_a_regular_file_is_refused_and_left_alone(tmp_path):
    folder = tmp_path / "outdir"
    folder.mkdir()
    with pytest.raises(InvalidInputError, match=r"outdir is a directory, not a file") as error:
        write_json(folder, {"format": "x", "version": 1})
    assert ".tmp" not in str(error.value)
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    with pytest.raises(InvalidInputError, match=r"fifo\.json is a FIFO \(named pipe\), not a file"):
        write_json(fifo, {"format": "x", "version": 1})
    link = tmp_path / "null.json"
    link.symlink_to(os.devnull)
    with pytest.raises(
        InvalidInputError, match=r"null\.json \(a link to /dev/null\) is a character device"
    ):
        write_json(link, {"format": "x", "version": 1})
    assert folder.is_dir()
    assert stat.S_ISFIFO(fifo.stat().st_mode)
    assert stat.S_ISCHR(os.stat(os.devnull).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo.json", "null.json", "outdir"]


def test_a_symbolic_link_is_followed_and_kept(tmp_path):
    (tmp_path / "real").mkdir()
    link = tmp_path / "link.json"
    link.symlink_to(tmp_path / "real" / "a.json")
    write_json(link, {"format": "x", "version": 1})
    write_json(link, {"format": "x", "version": 2})
    assert link.is_symlink()
    assert read_json(tmp_path / "real" / "a.json", "x", {2})["version"] == 2
    assert sorted(p.name for p in (tmp_path / "real").iterdir()) == ["a.json"]


def test_write_errors_name_the_target_never_the_temporary(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(FileWriteError, match=r"cannot write .*file/a/b\.json: .*/file is a file"):
        write_json(blocker / "a" / "b.json", {"format": "x", "version": 1})

    def refuse(source, target):
        raise IsADirectoryError(21, "Is a directory", str(source), str(target))

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OSError, match=r"^cannot write .*/c\.json: Is a directory$") as error:
        write_json(tmp_path / "c.json", {"format": "x", "version": 1})
    assert isinstance(error.value, FileWriteError)
    assert error.value.errno == 21
    assert ".tmp" not in str(error.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.parametrize("version", ["{}", "[1]", "true", '"1"', "1.0"])
def test_a_version_of_another_type_is_a_format_error(tmp_path, version):
    # Found by fuzz/model_sidecar.py: a dict version raised TypeError (unhashable), and
    # `true` passed as version 1.
    path = tmp_path / "e.json"
    path.write_text(f'{{"format": "x", "version": {version}}}')
    with pytest.raises(FileFormatError, match=r"e\.json has version .* this hrca reads \[1\]"):
        read_json(path, "x", {1})
