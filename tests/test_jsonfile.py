"""Versioned JSON files: atomic writes and clear errors."""

import json
import os

import pytest

from hrca.errors import FileFormatError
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
