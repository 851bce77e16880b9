"""Versioned JSON documents, written atomically (`hrca.files`) and read back with clear errors.

Every document hrca writes is a JSON object with two header fields, ``"format"`` (what the
file is, e.g. ``"hrca.dmp.pose"``) and ``"version"`` (an integer), then its content.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, Self, TypeVar

from hrca.errors import FileFormatError, InvalidInputError
from hrca.files import atomic_write, write_error

Loaded = TypeVar("Loaded")


def write_json(path: str | os.PathLike, document: dict[str, Any]) -> None:
    """Write `document` to `path` atomically: a crash leaves the old file or the new one.

    Raises
    ------
    ValueError
        If the document holds NaN or Inf, or is not JSON.
    InvalidInputError, FileWriteError
        As `atomic_write`.
    """
    text = json.dumps(document, indent=1, allow_nan=False)
    with atomic_write(path) as temporary:
        try:
            temporary.write_text(text + "\n", encoding="utf-8")
        except OSError as error:
            raise write_error(path, error) from error


def read_json_object(path: str | os.PathLike) -> dict[str, Any]:
    """Read a JSON file that holds an object (any JSON, hrca's or another tool's).

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    FileFormatError
        If the file is not JSON or does not hold an object.
    """
    path = Path(path)
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise FileFormatError(f"{path} is not a valid JSON file: {error}") from error
    if not isinstance(document, dict):
        raise FileFormatError(f"{path} must hold a JSON object, got {type(document).__name__}")
    return document


def read_json(path: str | os.PathLike, expected_format: str, versions: set[int]) -> dict[str, Any]:
    """Read a document written by `write_json`, checking its format and version.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    FileFormatError
        If the file is not JSON, not an object, or of another format or an unsupported version.
    """
    path = Path(path)
    document = read_json_object(path)
    found = document.get("format")
    if found != expected_format:
        raise FileFormatError(f"{path} has format {found!r}, expected {expected_format!r}")
    version = document.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version not in versions:
        raise FileFormatError(
            f"{path} has version {version!r} of {expected_format}; "
            f"this hrca reads {sorted(versions)}"
        )
    return document


def load_document(
    from_dict: Callable[[dict[str, Any]], Loaded], document: dict[str, Any], path: str | os.PathLike
) -> Loaded:
    """``from_dict(document)``, turning a missing or bad field into a FileFormatError.

    Raises
    ------
    FileFormatError
        If a field is missing or bad (the message names `path`).
    """
    try:
        return from_dict(document)
    except KeyError as error:
        raise FileFormatError(f"{path}: missing field {error}") from error
    except (InvalidInputError, TypeError, AttributeError) as error:
        raise FileFormatError(f"{path}: {error}") from error


class JsonDocument:
    """A mixin for objects stored as one JSON document.

    Set FORMAT (and VERSION, the version written, and READS, the versions read, if older
    ones are still read) and define `to_dict` / `from_dict`; `save` and `load` follow.
    """

    FORMAT: ClassVar[str]
    VERSION: ClassVar[int] = 1
    READS: ClassVar[frozenset[int]] = frozenset()

    def to_dict(self) -> dict[str, Any]:
        """The documented JSON form, header included."""
        raise NotImplementedError

    @classmethod
    def from_dict(cls, document: dict[str, Any]) -> Self:
        """Inverse of `to_dict`.

        Raises
        ------
        InvalidInputError, KeyError
            On bad content.
        """
        raise NotImplementedError

    def save(self, path: str | os.PathLike) -> None:
        """Write the document to `path` (atomic)."""
        write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> Self:
        """Read a document written by `save`.

        Raises
        ------
        FileNotFoundError
            If there is no such file.
        FileFormatError
            Naming what is wrong with it.
        """
        versions = set(cls.READS) | {cls.VERSION}
        return load_document(cls.from_dict, read_json(path, cls.FORMAT, versions), path)
