"""Writing a folder of files so that nothing is lost: the folder is built beside the target
and renamed onto it once complete (the folder counterpart of `hrca.files.atomic_write`)."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from hrca.errors import InvalidInputError
from hrca.files import write_error


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike, *, overwrite: bool = False) -> Iterator[Path]:
    """A new empty folder beside `path` for the caller to fill, renamed onto `path` when the
    block ends (removed if it raises).

    An existing `path` is refused unless `overwrite`; with it, the old folder is moved aside
    and deleted only once the new one is in place, so a crash leaves one of them whole (the
    old one possibly under ``.NAME.XXXXXXXX.old``).

    Raises
    ------
    InvalidInputError
        If `path` exists and `overwrite` is not set, or is not a folder.
    FileWriteError
        If the folder cannot be created or renamed.
    """
    path = Path(path)
    if path.exists() or path.is_symlink():
        if not path.is_dir() or path.is_symlink():
            raise InvalidInputError(f"{path} exists and is not a folder: give a folder to write")
        if not overwrite:
            raise InvalidInputError(f"{path} exists; pass overwrite=True to replace it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        building = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    except OSError as error:
        raise write_error(path, error) from error
    try:
        yield building
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".old"))
            os.replace(path, old / path.name)
        os.replace(building, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except OSError as error:
        shutil.rmtree(building, ignore_errors=True)
        raise write_error(path, error) from error
    except BaseException:
        shutil.rmtree(building, ignore_errors=True)
        raise


__all__ = ["atomic_folder"]
